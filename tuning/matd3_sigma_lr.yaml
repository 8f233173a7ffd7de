# Evidence study (docs/tuning.md): sigma and the actor/critic learning rates of MATD3 at N=3 (on the assignment
# encoding, the default), ~3-4 min per complete trial on 2 shared CPU cores. Everything else keeps TrainConfig's
# defaults (gamma 0.95, tau 0.01, batch 256, noise 0.2). At this budget the default settings reach TCR 0.3-0.5.
algo: matd3
objective: tcr
budget: 240000           # 10,000 vector steps of 8 envs x 3 UAVs
n_evaluations: 2
search: [sigma, learning_rate, critic_learning_rate]
sampler: tpe
n_startup_trials: 10
pruner: median
n_warmup_evaluations: 1
population_size: 20
seed: 0
max_retry: 2
heartbeat_interval: 60
grace_period: 180
train:
  n_uavs: 3
  policy_gradient: replayed   # eq. 4, MATD3's default when the study ran (joint since 0.2.2)
  n_envs: 8
  learning_starts: 2400
  eval_episodes: 50
  eval_seed: 20191115
  checkpoint_freq: 0
  save_replay_buffer: false
  progress_bar: false
  verbose: 0
