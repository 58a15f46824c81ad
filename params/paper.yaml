# The paper's own numbers (Table 1), shown beside ours. Not inputs of any run.
table1:
  enkf-200:    {rmse_omega1: 0.02351, rmse_omega2: 0.0352,  time: 4.372, unit: "rad/s, rad/s, s", source: "paper Table 1"}
  enkf_sr-200: {rmse_omega1: 0.0201,  rmse_omega2: 0.0315,  time: 4.721, unit: "rad/s, rad/s, s", source: "paper Table 1"}
  enkf-300:    {rmse_omega1: 0.02247, rmse_omega2: 0.03309, time: 6.845, unit: "rad/s, rad/s, s", source: "paper Table 1"}
  enkf_sr-300: {rmse_omega1: 0.0195,  rmse_omega2: 0.02883, time: 7.213, unit: "rad/s, rad/s, s", source: "paper Table 1"}
accuracy_claim: {value: 96, unit: "%", source: "paper abstract and section 5 ('accuracy more than 96 %', undefined there)"}
