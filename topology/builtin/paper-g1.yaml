# Leaderless example of the paper, section 6.1 (network G1, Figure 1).
# Bipartition V1 = {1, 2, 5}, V2 = {3, 4}. The paper prints A_12[2][1] = 1.641 against
# A_12[1][2] = 1.64; a matrix weight is symmetric, so both entries are stored as 1.64.
name: paper-g1
dimension: 3
agents: ["1", "2", "3", "4", "5"]
edges:
  - {between: ["1", "2"], weight: [[10.14, 1.64, -2.16], [1.64, 10.06, -1.58], [-2.16, -1.58, 12.45]]}
  - {between: ["2", "3"], weight: [[-9.75, 1.87, 4.69], [1.87, -7.17, 0.72], [4.69, 0.72, -9.51]]}
  - {between: ["1", "5"], weight: [[12.42, -1.51, -1.07], [-1.51, 11.52, -1.1], [-1.07, -1.1, 14.4]]}
  - {between: ["2", "5"], weight: [[3.03, -2.21, 3.92], [-2.21, 4.58, -1.63], [3.92, -1.63, 5.6]]}
  - {between: ["3", "4"], weight: [[7.36, 4.67, 5.13], [4.67, 10.89, -2.31], [5.13, -2.31, 9.92]]}
  - {between: ["4", "5"], weight: [[-4.88, -3.07, 0.46], [-3.07, -2.82, -2.03], [0.46, -2.03, -6.13]]}
protocol: {saturation: 0.5, rho: 0.9, delta: 1.0, beta: 1.0, theta: 0.5, psi0: 0.5}
horizon: 6.0
