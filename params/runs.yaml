# Which runs make up the report. Every combination of the lists in `table1` is one papermill
# execution of notebooks/estimate.ipynb (named SCENARIO-METHOD-N); adding a method or an
# ensemble size is one edit here.
table1:
  scenarios:      {value: [free, reach], unit: "1", source: "free: paper eq. 2; reach: the paper's title (design.md section 3)"}
  methods:        {value: [enkf, enkf_sr], unit: "1", source: "paper sections 3 and 4"}
  ensemble_sizes: {value: [200, 300], unit: members, source: "paper Table 1"}
  seed:           {value: 1, unit: "1", source: "assumed: the single run shown in the figures and the recording"}
filter:
  sr_obs_cov: {value: sampled, unit: "1", source: "paper eq. 28: C = S S^T + E E^T ('sampled'); 'exact' uses (N-1) R"}
recording:
  max_ensemble_points: {value: 300, unit: members, source: "assumed: members drawn per step in the Rerun point cloud"}
