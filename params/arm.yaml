# The arms, each link's values as a list (shoulder first). `paper` is the two-link arm of the
# paper's section 2, the one every execution of the reproduction uses; `human` and `chain` are
# the multi-DOF arms (docs/setup.md, "The arms").
#
# The paper gives no numbers for its arm; these are the arm of Li & Todorov (2004), the most
# reproduced parameter set of this exact model. Inertias are about each link's centre of mass:
# I = I_joint - m Lg^2 (Li & Todorov give 0.025 and 0.045 kg m^2 about the joints).
paper:
  m:  {value: [1.4, 1.0],       unit: kg,     source: "assumed: Li & Todorov (2004), upper arm and forearm masses"}
  L:  {value: [0.30, 0.33],     unit: m,      source: "assumed: Li & Todorov (2004), upper arm and forearm lengths"}
  Lg: {value: [0.11, 0.16],     unit: m,      source: "assumed: Li & Todorov (2004), joint to centre of mass (shoulder to upper arm's, elbow to forearm's)"}
  I:  {value: [0.00806, 0.0194], unit: kg m^2, source: "assumed: Li & Todorov (2004) 0.025 about the shoulder and 0.045 about the elbow, minus m Lg^2"}
  B:
    value: [[0.05, 0.025], [0.025, 0.05]]
    unit: N m s/rad
    source: "assumed: Li & Todorov (2004) joint viscosity; the paper's eq. 1 has B symbolic"

# A three-link planar human arm (shoulder, elbow, wrist: upper arm, forearm, hand) from the
# segment table of Winter, Biomechanics and Motor Control of Human Movement (4th ed., 2009),
# Table 4.1 (Dempster's cadaver data) and Fig. 4.1 (segment lengths as fractions of height, after
# Drillis & Contini): m = mass_fraction body_mass, L = length_fraction height,
# Lg = com_fraction L, I = m (gyration_fraction L)^2 about the centre of mass.
human:
  body_mass:         {value: 70.0,                  unit: kg, source: "assumed: an adult of 70 kg"}
  height:            {value: 1.75,                  unit: m,  source: "assumed: an adult of 1.75 m"}
  mass_fraction:     {value: [0.028, 0.016, 0.006], unit: "1", source: "assumed: Winter (2009) Table 4.1: segment mass / body mass (upper arm, forearm, hand)"}
  length_fraction:   {value: [0.186, 0.146, 0.108], unit: "1", source: "assumed: Winter (2009) Fig. 4.1: segment length / height (upper arm, forearm, hand)"}
  com_fraction:      {value: [0.436, 0.430, 0.506], unit: "1", source: "assumed: Winter (2009) Table 4.1: centre of mass from the proximal joint / segment length"}
  gyration_fraction: {value: [0.322, 0.303, 0.297], unit: "1", source: "assumed: Winter (2009) Table 4.1: radius of gyration about the centre of mass / segment length"}
  B:
    value: [[0.05, 0.025, 0.0], [0.025, 0.05, 0.0], [0.0, 0.0, 0.02]]
    unit: N m s/rad
    source: "assumed: the paper arm's shoulder and elbow viscosity, and 0.02 at the wrist (no coupling)"

# The multi-DOF study's family: n uniform links (thin rods) of one total mass and length for
# every n, each joint's viscosity scaled as (2/n)^3 with its link's inertia (armlib.arms).
chain:
  total_mass:   {value: 2.4,  unit: kg,        source: "assumed: the paper arm's m1 + m2"}
  total_length: {value: 0.63, unit: m,         source: "assumed: the paper arm's L1 + L2"}
  viscosity:    {value: 0.05, unit: N m s/rad, source: "assumed: the paper arm's B11, for the two-link member; (2/n)^3 of it per joint at n links"}
