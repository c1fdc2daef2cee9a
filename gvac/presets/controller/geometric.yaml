# Lee, Leok and McClamroch (2010) on SO(3), gains for this vehicle (see baselines.GeometricParams).
kind: geometric
k_R: [6.75, 6.75, 9.0]
k_Omega: [0.81, 0.81, 1.08]
k_x: 16.1
k_v: 9.7
