# The two-link arm of the paper's section 2. The paper gives no numbers; these are the arm of
# Li & Todorov (2004), the most reproduced parameter set of this exact model (docs/setup.md, "The arm").
# Inertias are about each link's centre of mass: I = I_joint - m Lg^2 (Li & Todorov give 0.025 and
# 0.045 kg m^2 about the joints).
m1:  {value: 1.4,     unit: kg,        source: "assumed: Li & Todorov (2004), upper arm mass"}
m2:  {value: 1.0,     unit: kg,        source: "assumed: Li & Todorov (2004), forearm mass"}
L1:  {value: 0.30,    unit: m,         source: "assumed: Li & Todorov (2004), upper arm length"}
L2:  {value: 0.33,    unit: m,         source: "assumed: Li & Todorov (2004), forearm length"}
Lg1: {value: 0.11,    unit: m,         source: "assumed: Li & Todorov (2004), shoulder to upper arm centre of mass"}
Lg2: {value: 0.16,    unit: m,         source: "assumed: Li & Todorov (2004), elbow to forearm centre of mass"}
I1:  {value: 0.00806, unit: kg m^2,    source: "assumed: Li & Todorov (2004) 0.025 about the shoulder, minus m1 Lg1^2"}
I2:  {value: 0.0194,  unit: kg m^2,    source: "assumed: Li & Todorov (2004) 0.045 about the elbow, minus m2 Lg2^2"}
B:
  value: [[0.05, 0.025], [0.025, 0.05]]
  unit: N m s/rad
  source: "assumed: Li & Todorov (2004) joint viscosity; the paper's eq. 1 has B symbolic"
