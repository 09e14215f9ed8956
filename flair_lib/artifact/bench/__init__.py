"""Speed: the rollout throughput measurements (``throughput``) and ``make bench``'s suite of ratios
(``suite``).
"""
