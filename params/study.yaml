# The parameter study, the calibration and the reference estimators (docs/setup.md, "The study").
# The paper states none of the noise levels, the first-guess spread, the time step, the RMSE
# window or the truth's initial state; the study maps the paper's claims over them. Every grid point is a Monte Carlo of each
# method and ensemble size on the `free` scenario, on the seeds of runs.yaml's monte_carlo
# (first_seed, first_seed + 1, ...: common random numbers with Table 1).
study:
  grid:           {value: maps, unit: "1", source: "assumed: 'maps': the 2-D maps R sd x Q sd, R sd x guess spread and omega0_1 x omega0_2 (the other parameters at noise.yaml's and scenario.yaml's values) plus 1-D scans of dt, theta0_1 and theta0_2; 'full': every combination of the lists (expensive: their product)"}
  methods:        {value: [enkf, enkf_sr], unit: "1", source: "paper sections 3 and 4"}
  ensemble_sizes: {value: [20, 200, 300], unit: members, source: "paper Table 1 (200, 300), and 20 to show a small ensemble"}
  seeds:          {value: 30, unit: runs, source: "assumed: seeds per grid point, enough for the paired differences' 95 % intervals"}
  burn_in:        {value: 1.0, unit: s, source: "assumed: the second RMSE window starts after this time (the first tenth of a second carries almost all of the all-steps error)"}
  r_sd:           {value: [0.001, 0.005, 0.015, 0.05], unit: rad, source: "assumed: angle measurement noise sd, roughly log-spaced from 0.001 to 0.05 with noise.yaml's 0.005 (optical encoders to potentiometers)"}
  q_sd:           {value: [0.0001, 0.001, 0.01], unit: rad/s per step, source: "assumed: velocity process noise sd per step, log-spaced around noise.yaml's 0.001"}
  guess_omega_sd: {value: [0.1, 1.0, 3.0], unit: rad/s, source: "assumed: first-guess spread of the velocities, around noise.yaml's 1.0"}
  dt:             {value: [0.002, 0.01, 0.05], unit: s, source: "assumed: time steps around scenario.yaml's 0.01 (0.002 rather than 0.001: half the cost), horizon kept; Q stays per step"}
  omega0_1:       {value: [0.3, 0.6, 1.0], unit: rad/s, source: "assumed: the free arm's initial shoulder velocity (the truth's; the first guess stays at 0), from scenario.yaml's 1.0 down to where the paper's EnKF omega1 RMSE lies"}
  omega0_2:       {value: [-1.5, -1.0, -0.5], unit: rad/s, source: "assumed: the free arm's initial elbow velocity, around scenario.yaml's -1.0"}
  theta0_1:       {value: [0.0, 0.7853981633974483, 1.5707963267948966], unit: rad, source: "assumed: the initial shoulder angle, 0, 45 (scenario.yaml's) and 90 deg: a short scan"}
  theta0_2:       {value: [0.7853981633974483, 1.5707963267948966, 2.356194490192345], unit: rad, source: "assumed: the initial elbow angle, 45, 90 (scenario.yaml's) and 135 deg: a short scan"}
calibration:
  parameters: {value: [omega0_1, omega0_2], unit: "1", source: "assumed: the truth's initial velocities: 96-98 % of the all-steps error is the first tenth of a second, the transient from the first guess (velocity 0) to the true velocity, so each joint's RMSE is set mostly by its own initial velocity (identifiable: one per target); the noise stays at noise.yaml's physical values"}
  start:      {value: [1.0, -1.0], unit: "rad, rad/s per step, rad/s", source: "assumed: scenario.yaml's free.omega0, in the order of parameters (units: r_sd rad, q_sd rad/s per step, guess_omega_sd and omega0_j rad/s, theta0_j rad)"}
  lower:      {value: [0.02, -5.0], unit: "rad, rad/s per step, rad/s", source: "assumed: bounds of the fit, each of its start's sign (the fit keeps the direction of each joint's motion), beyond the study's range"}
  upper:      {value: [5.0, -0.02], unit: "rad, rad/s per step, rad/s", source: "assumed: bounds of the fit, each of its start's sign, beyond the study's range"}
  targets:       {value: enkf-200, unit: "1", source: "paper Table 1: the cell of paper.yaml whose RMSE omega1, omega2 the fit must match"}
  method:        {value: enkf, unit: "1", source: "paper Table 1: the method of that cell"}
  ensemble_size: {value: 200, unit: members, source: "paper Table 1"}
  seeds:         {value: 100, unit: runs, source: "assumed: seeds of every evaluation of the objective (the same each time: a deterministic objective), runs.yaml's Table 1 seeds: the fitted cell then matches on the very seeds Table 1 reports"}
  max_evaluations: {value: 40, unit: runs, source: "assumed: Monte Carlo evaluations allowed to least_squares (its max_nfev; the Jacobian's come on top)"}
references:
  methods:       {value: [ekf, ukf, baseline], unit: "1", source: "armlib.methods: the extended and unscented Kalman filters and the Savitzky-Golay derivative of the measured angles"}
  ensemble_size: {value: 300, unit: members, source: "assumed: meaningless for these methods; their first guess (mean and covariance) is still drawn from this many members"}
  seeds:         {value: 100, unit: runs, source: "assumed: the Table 1 seeds"}
  pf_particles:  {value: [1000, 3000, 6000, 12000], unit: particles, source: "assumed: the particle filter's convergence, in the default and the calibrated set-up (the report tests its plateau from the second-largest count to the largest); Table 1 uses the largest. Measured on 10 seeds: in the calibrated set-up the mean RMSE after the burn-in still fell by 6-9 % from 3000 to 6000 particles, and moved by at most 3 % from 6000 to 12000"}
  pf_seeds:      {value: 10, unit: runs, source: "assumed: the first seeds of Table 1 (the particle filter costs about 20 times an EnKF at 3000 particles, and its cost grows with the count: fewer seeds keep the build's time)"}
# The multi-DOF study (docs/setup.md, "The multi-DOF study"): arm.yaml's chain family at n links,
# released free (tau = 0) from scenario.yaml's free start spread over the links (the shoulder at
# free.theta0[0], the other joints sharing free.theta0[1] evenly; the joints' velocities
# free.omega0[0], free.omega0[1], free.omega0[0], ... in turn), its n angles measured with
# noise.yaml's noise levels. At each (n, N) with N > n: each method on its own seeds after its
# inflation is tuned on separate seeds, and untuned (the paper's filters have no inflation).
dof:
  links:          {value: [2, 3, 4, 6, 8, 12, 16], unit: links, source: "assumed: from the paper's two joints up to a state of 32, where 5-20 members are fewer than the state"}
  ensemble_sizes: {value: [5, 10, 20, 50, 100, 200, 300], unit: members, source: "assumed: roughly log-spaced up to the paper's 200 and 300; at n links only the sizes N > n run (the sampled square root's innovation covariance has rank at most N - 1 and needs N > n observations)"}
  methods:        {value: [enkf, enkf_sr], unit: "1", source: "paper sections 3 and 4"}
  reference:      {value: ukf, unit: "1", source: "assumed: the unscented Kalman filter, the ensemble filters' limit for a nearly linear, nearly Gaussian problem (the headline's yardstick)"}
  seeds:          {value: [40, 40, 40, 24, 12, 6, 4], unit: runs, source: "assumed: test seeds per point, one count per ensemble size (in its order), first_seed (runs.yaml) onwards, shared by both methods and the reference (paired): many where the runs are cheap and scatter most (small N, where filters diverge), few where both filters have converged"}
  tuning_seeds:   {value: [8, 8, 8, 4, 2, 1, 1], unit: runs, source: "assumed: seeds the inflation is tuned on, one count per ensemble size, from first_seed + 100000: never a test seed (DAPPER's basic_3a tunes the same way); one at 200 and 300 members, where every earlier build chose no inflation at every n (the filters have converged there)"}
  inflation:      {value: [1.0, 1.05, 1.2], unit: "1", source: "assumed: multiplicative inflation of the analysed anomalies tried per method and point, 1 (none) first"}
  duration:       {value: 1.5, unit: s, source: "assumed: 150 steps at scenario.yaml's dt, 100 of them after the burn-in; the study's runs are short to keep the warm rebuild's budget (the free arm's transient is over within the burn-in)"}
  burn_in:        {value: 0.5, unit: s, source: "assumed: the RMSE after the burn-in starts here (the transient from the first guess' zero velocities is over within a tenth of a second at two links)"}
  divergence:     {value: 0.1, unit: rad/s, source: "assumed: a run diverged when its filter raises a FilterError or its velocities' RMSE after the burn-in exceeds this: twenty times a converged filter's (about 0.005 rad/s), a tenth of the initial velocities"}
  within:         {value: 0.05, unit: "1", source: "assumed: the headline counts a method's mean velocity RMSE after the burn-in as the reference's when within this fraction of it"}
# The closed loop (docs/setup.md, "The closed loop"): a computed-torque controller tracking the
# reach scenario's planned joint motion, the angle fed back from the measurements (eq. 5), the
# velocity from each estimator (armlib.control). Every estimator on the same seeds (common
# random numbers), with the exact arm model and with the model error; the largest stable Kd
# per estimator by bisection.
closed_loop:
  kp:             {value: [158.0, 158.0], unit: 1/s^2, source: "assumed: kp = w^2 with w = 2 pi 2 Hz = 12.6 rad/s per joint, a tracking bandwidth well below the 100 Hz sampling (w dt = 0.13) and the EnKF's velocity noise"}
  kd:             {value: [25.1, 25.1], unit: 1/s, source: "assumed: kd = 2 zeta w with zeta = 1 (critically damped error dynamics, no overshoot), far below the sampled loop's limit 2 / dt = 200 1/s"}
  estimators:     {value: [truth, enkf, enkf_sr, ukf, ekf, baseline, finite_difference], unit: "1", source: "assumed: the ideal (the plant's own velocity), the paper's two filters, the references of the study, and the plain finite difference of the measured angles a controller without a filter would use"}
  ensemble_sizes: {value: [200, 300], unit: members, source: "paper Table 1: enkf and enkf_sr run at each; ukf, ekf and baseline once, their first guess drawn from the largest"}
  seeds:          {value: 10, unit: runs, source: "assumed: runs.yaml's monte_carlo.first_seed onwards, the same for every estimator (paired, common random numbers); few, to keep the loop's share of the build under a minute of CPU"}
  duration:       {value: 4.0, unit: s, source: "assumed: the reach scenario's four out-and-back reaches (4 x (0.7 s move + 0.3 s hold)), 400 steps"}
  model_error:    {value: 1.1, unit: "1", source: "assumed: the controller's and the estimators' arm model has both masses and the viscosity B scaled by this (+10 %, a patient's arm known only roughly); the plant keeps arm.yaml's"}
  kd_low:         {value: 5.0, unit: 1/s, source: "assumed: the Kd bisection's lower end (a fifth of the nominal kd)"}
  kd_high:        {value: 400.0, unit: 1/s, source: "assumed: the Kd bisection's upper end, twice the ideal loop's limit 2 / dt"}
  kd_iterations:  {value: 5, unit: "1", source: "assumed: bisection steps on a log scale: the bracket 5-400 1/s narrowed to a factor 80^(1/32) = 1.15"}
  kd_seeds:       {value: 3, unit: runs, source: "assumed: the bisection's seeds, the loop's first: a gain is stable when none of them diverges (fewer seeds keep the cost down)"}
  kd_duration:    {value: 2.0, unit: s, source: "assumed: the bisection's horizon, the first two reaches (half the cost of the whole horizon): an unstable loop passes the bound within a few dozen steps, except just past its limit, where the error grows too slowly to pass it in 2 s (measured: the filters' margins read 202-231 1/s over 2 s, 176-202 over 4 s, the baseline's 17-20 against 15-17, one bisection step apart each; the truth's the same, 202-231)"}
  bound:          {value: 0.5, unit: rad, source: "assumed: a loop diverged once a joint's tracking error passes this (armlib.control.DIVERGED_BOUND), a hundred times the converged loops' error"}
