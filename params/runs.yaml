# Which runs make up the report. Every combination of the lists in `table1` is one papermill
# execution of notebooks/estimate.ipynb (named SCENARIO-METHOD-N); adding a method or an
# ensemble size is one edit here. `limits.memory` is the memory every execution must fit in.
table1:
  scenarios:      {value: [free, reach], unit: "1", source: "free: paper eq. 2; reach: the paper's title (docs/setup.md)"}
  methods:        {value: [enkf, enkf_sr], unit: "1", source: "paper sections 3 and 4"}
  ensemble_sizes: {value: [200, 300], unit: members, source: "paper Table 1"}
  seed:           {value: 1, unit: "1", source: "assumed: the single run shown in the figures and the recording"}
filter:
  sr_obs_cov: {value: sampled, unit: "1", source: "paper eq. 28: C = S S^T + E E^T ('sampled'); 'exact' uses (N-1) R"}
recording:
  max_ensemble_points: {value: 300, unit: members, source: "assumed: members drawn per step in the Rerun point cloud"}
monte_carlo:
  seeds:          {value: 100, unit: runs, source: "assumed: seeds per Table 1 cell; each seed a new truth, new measurements and a new first guess"}
  first_seed:     {value: 1000, unit: "1", source: "assumed: seeds first_seed, first_seed + 1, ...; shared by every method and size (paired comparisons)"}
  timing_repeats: {value: 7, unit: runs, source: "assumed: single runs timed per Table 1 cell (the first seeds), for the median filter time"}
  block_seeds:    {value: 100, unit: runs, source: "assumed: seeds per Monte Carlo execution; a cell with more is split into blocks of this many seeds (separate executions, e.g. on a cluster), merged in seed order into the same numbers"}
  timing_best_of: {value: 2, unit: runs, source: "assumed: each timed seed is run this many times and the fastest kept (as timeit does): outliers from the machine drop out"}
sweep:
  scenarios:      {value: [free, reach], unit: "1", source: "assumed: both scenarios"}
  methods:        {value: [enkf, enkf_sr], unit: "1", source: "paper sections 3 and 4"}
  ensemble_sizes: {value: [10, 20, 50, 100, 200, 300, 500, 1000, 3000], unit: members, source: "assumed: roughly log-spaced from 10 to 3000, with the paper's 200 and 300 (more: add sizes here)"}
  seeds:          {value: 20, unit: runs, source: "assumed: seeds per sweep point (Table 1 cells keep monte_carlo.seeds)"}
  timing_repeats: {value: 2, unit: runs, source: "assumed: single runs timed per sweep point (a cost-against-N curve on a log scale; the timing runs alone, so each run here is wall time of the build)"}
limits:
  memory: {value: 8, unit: GiB, source: "assumed: the memory every execution's estimate must fit in (armlib.pipeline.memory), stated here rather than read from the machine so that every machine gives the same answer; raise it on a larger machine"}
