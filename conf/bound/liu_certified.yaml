# The liu tube in a contraction metric certified on a box: metrics are fitted where the
# contraction is hardest on the box, then each one's L_M is certified over the whole box and
# all of U. A declared system is certified by pipeline/certify (vertex enumeration in the
# coordinates its Jacobian is affine in, branch and bound on outward-rounded interval
# enclosures in the rest); the hand-written quadrotor by its own derivation (its (v, θ̇)
# vertices on a θ grid plus a Lipschitz-in-θ margin). The MPC keeps the nominal in the box
# shrunk by the tube's shadow, so the actual state stays where L_M holds. Not a sampled
# lower bound: a certificate.
name: liu_certified
eps: null
dt: null
# the box {low: [...], high: [...]} (n entries, null: unbounded, allowed where the Jacobian
# does not depend on the coordinate); null: the system's lipschitz_region
box: null
# generic certificate: stop once within tol of the largest sampled value, or after budget
# sub-boxes; refits: rounds of refitting each metric on its own certificate's worst members
tol: 1.0e-4
budget: 50000
# also bound each sub-box to second order (pipeline/certify/contraction.py): for an f of smooth
# operations only; its excess shrinks like the sub-box's width squared, at a higher cost per
# sub-box (what wide boxes of many coordinates need)
second_order: false
refits: 4
# hand-written certificate (the quadrotor class): θ spacing of its grid (the margin is linear
# in it), and of the vertices the metrics are fitted on
grid: 1.0e-3
fit_spacing: 0.1
metric:
  states: 200
  check_states: 20000
  conditions: [3, 10, 100, 1000]
  tol: 1.0e-5
  rounds: 2
  added: 100
  cache: results/cache/metrics
