version: 1
disable_existing_loggers: false
