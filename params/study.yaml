# The parameter study, the calibration and the reference estimators (docs/setup.md, "The study").
# The paper states none of the noise levels, the first-guess spread, the time step or the RMSE
# window; the study maps the paper's claims over them. Every grid point is a Monte Carlo of each
# method and ensemble size on the `free` scenario, on the seeds of runs.yaml's monte_carlo
# (first_seed, first_seed + 1, ...: common random numbers with Table 1).
study:
  grid:           {value: maps, unit: "1", source: "assumed: 'maps': the 2-D maps R sd x Q sd and R sd x guess spread (the other parameters at noise.yaml's and scenario.yaml's values) plus a 1-D scan of dt; 'full': every combination of the four lists (expensive: their product)"}
  methods:        {value: [enkf, enkf_sr], unit: "1", source: "paper sections 3 and 4"}
  ensemble_sizes: {value: [20, 200, 300], unit: members, source: "paper Table 1 (200, 300), and 20 to show a small ensemble"}
  seeds:          {value: 30, unit: runs, source: "assumed: seeds per grid point, enough for the paired differences' 95 % intervals"}
  burn_in:        {value: 1.0, unit: s, source: "assumed: the second RMSE window starts after this time (the first tenth of a second carries almost all of the all-steps error)"}
  r_sd:           {value: [0.001, 0.005, 0.015, 0.05], unit: rad, source: "assumed: angle measurement noise sd, roughly log-spaced from 0.001 to 0.05 with noise.yaml's 0.005 (optical encoders to potentiometers)"}
  q_sd:           {value: [0.0001, 0.001, 0.01], unit: rad/s per step, source: "assumed: velocity process noise sd per step, log-spaced around noise.yaml's 0.001"}
  guess_omega_sd: {value: [0.1, 1.0, 3.0], unit: rad/s, source: "assumed: first-guess spread of the velocities, around noise.yaml's 1.0"}
  dt:             {value: [0.002, 0.01, 0.05], unit: s, source: "assumed: time steps around scenario.yaml's 0.01 (0.002 rather than 0.001: half the cost), horizon kept; Q stays per step"}
calibration:
  parameters: {value: [r_sd, guess_omega_sd], unit: "1", source: "assumed: the two parameters that move the all-steps RMSE most (the study's maps: it is the initial transient's, set by the measurement noise and the first-guess spread; Q sd below 1e-3 hardly moves it)"}
  start:      {value: [0.005, 1.0], unit: "rad, rad/s per step, rad/s", source: "assumed: noise.yaml's levels, in the order of parameters (units: r_sd rad, q_sd rad/s per step, guess_omega_sd rad/s)"}
  lower:      {value: [0.0002, 0.02], unit: "rad, rad/s per step, rad/s", source: "assumed: bounds of the fit, about 5 times beyond the study's range"}
  upper:      {value: [0.25, 20.0], unit: "rad, rad/s per step, rad/s", source: "assumed: bounds of the fit, about 5 times beyond the study's range"}
  targets:       {value: enkf-200, unit: "1", source: "paper Table 1: the cell of paper.yaml whose RMSE omega1, omega2 the fit must match"}
  method:        {value: enkf, unit: "1", source: "paper Table 1: the method of that cell"}
  ensemble_size: {value: 200, unit: members, source: "paper Table 1"}
  seeds:         {value: 30, unit: runs, source: "assumed: seeds of every evaluation of the objective (the same each time: a deterministic objective)"}
  max_evaluations: {value: 40, unit: runs, source: "assumed: Monte Carlo evaluations allowed to least_squares (its max_nfev; the Jacobian's come on top)"}
references:
  methods:       {value: [ekf, ukf, baseline], unit: "1", source: "armlib.methods: the extended and unscented Kalman filters and the Savitzky-Golay derivative of the measured angles"}
  ensemble_size: {value: 300, unit: members, source: "assumed: meaningless for these methods; their first guess (mean and covariance) is still drawn from this many members"}
  seeds:         {value: 100, unit: runs, source: "assumed: the Table 1 seeds"}
  pf_particles:  {value: [300, 1000, 3000], unit: particles, source: "assumed: the particle filter's convergence; Table 1 uses the largest"}
  pf_seeds:      {value: 20, unit: runs, source: "assumed: the first seeds of Table 1 (the particle filter costs about 10 times an EnKF at 3000 particles)"}
