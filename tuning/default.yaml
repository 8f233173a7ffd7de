# The study stapp tune runs without --study-config (equal to StudyConfig() in stapp_sb3/tuning/study_config.py).
algo: matd3              # td3 | ddpg | maddpg | matd3
objective: tcr           # tcr: maximize TCR | multi: maximize TCR, minimize CPBAA + CPBAT (Pareto front)
budget: 1500000          # training timesteps (VecEnv rows) of one trial: ~10 min of MATD3 at N=3 on one core
n_evaluations: 4         # eval_freq = budget // n_evaluations; the last evaluation's TCR is the trial's value
search: null             # dimensions to sample; null: the algorithm's whole space (stapp_sb3/tuning/search_spaces.py)
sampler: auto            # auto (TPE for tcr, NSGA-II for multi) | tpe | random | nsga2
n_startup_trials: 10     # random trials before TPE models; trials before the median pruner prunes
pruner: median           # median | halving | none (multi-objective studies never prune)
n_warmup_evaluations: 1  # evaluations of a trial before the median pruner may stop it
population_size: 20      # NSGA-II
seed: 0                  # sampler seed; worker k uses seed + k + trials already in the study
max_retry: 2             # reruns of a trial whose worker died
heartbeat_interval: 60   # RDB storage: seconds between heartbeats of a running trial
grace_period: 180        # RDB storage: seconds without heartbeat before a trial counts as dead
train:                   # TrainConfig values of every trial; sampled parameters override them
  n_uavs: 3
  n_envs: 8
  learning_starts: 2400
  eval_episodes: 50      # the fixed evaluation set: 50 layouts generated from eval_seed
  eval_seed: 20191115
  checkpoint_freq: 0
  save_replay_buffer: false
  progress_bar: false
  verbose: 0
