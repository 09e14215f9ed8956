# The one list of the book's pages. Every notebooks/<name> entry is also what `make book` executes.
format: jb-book
root: intro
parts:
  - caption: The artifact
    chapters:
      - file: reproducing
      - file: claims
      - file: settings
      - file: artifact
  - caption: Simulation core
    chapters:
      - file: domains
      - file: notebooks/kl_estimator_validation
      - file: notebooks/rollout_throughput
  - caption: Learning backbone
    chapters:
      - file: notebooks/airl_learning_curves
  - caption: Data
    chapters:
      - file: notebooks/reference_demonstrations
      - file: notebooks/demonstrations
  - caption: FLAIR
    chapters:
      - file: notebooks/table2_mixture_optimisers
      - file: notebooks/table4_policy_metrics
      - file: notebooks/task_reward_correlation
      - file: notebooks/episodes_to_likelihood
      - file: notebooks/infogail_comparison
      - file: notebooks/figure8_scalability
      - file: notebooks/table6_bcd_ablation
      - file: notebooks/table6_bcd_fall
      - file: notebooks/figure9_threshold_roc
  - caption: Table tennis (simulated)
    chapters:
      - file: notebooks/table_tennis_vision
      - file: notebooks/table_tennis_strikes
      - file: notebooks/table1_user_study
