# Comprehensive experiment with an abnormal condition (Sec. 8.6): the distributed MRS of Sec. 8.5,
# and Robot 6 fails while it executes Task 3; Robot 4 takes Task 3 over (Table 8.14).
# Thesis Chapter 8 (Tables 8.1 and 8.2). Positions in inches, speeds in inches per second.
name: ch8-abnormal
threshold: 0.05
cpts: thesis-as-run   # the tables the thesis's code ran with (docs/reproducing.md §2.2)
map:
  bounds: [[-30, -30], [30, 30]]   # a known open area
system: distributed
faults:
  # Robot 6 took Task 3 in the first MRTA process (Table 8.11). Table 8.14, printed after it failed,
  # has Robots 1-5 exactly as in the second process (Table 8.12, when Tasks 2 and 4 are released
  # at t=4), so it failed then, before any other robot's cost bin changed: one MRTA process
  # offers Tasks 1-4 with Robot 6 failed. Its driving condition is then Table 6.9's
  # (P(K=Good|J) = 0.001), which gives Robot 6's rows of Tables 8.14-8.16.
  - {at: 4, kind: robot_failure, robot: R6}
robots:
  - {id: R1, type: ST, other_tasks: 0, skills: [driving, camera], battery: 3.3, position: [0, -10], speed: 2.0}
  - {id: R2, type: ST, other_tasks: 0, skills: [driving, camera], battery: 3.1, position: [10, -10], speed: 2.0}
  - {id: R3, type: ST, other_tasks: 0, skills: [driving, camera], battery: 3.2, position: [10, 10], speed: 2.0}
  - {id: R4, type: ST, other_tasks: 0, skills: [driving, arm], battery: 3.3, position: [-10, -10], speed: 2.0}
  - {id: R5, type: ST, other_tasks: 0, skills: [driving, arm], battery: 3.1, position: [-10, 10], speed: 2.0}
  - {id: R6, type: ST, other_tasks: 0, skills: [driving, arm], battery: 3.2, position: [0, 10], speed: 2.0}
tasks:
  - {id: T1, robots: 1, skills: [driving, camera], target: [20, 20], priority: high, release: start}
  - {id: T2, robots: 1, skills: [driving, camera], target: [0, -20], priority: medium, release: "t=4"}
  - {id: T3, robots: 1, skills: [driving, arm], target: [20, 0], priority: high, release: start}
  - {id: T4, robots: 2, skills: [driving, arm], target: [-20, 0], priority: medium, release: "t=4"}
  # Table 8.15 offers Tasks 5 and 6 while Tasks 3 and 4 are still open (Robot 4 took Task 3 over
  # late), so in this run they came once Tasks 1 and 2 were done, not after all four.
  - {id: T5, robots: 2, skills: [driving], target: [20, -20], priority: low,
     release: [completed:T1, completed:T2]}
  - {id: T6, robots: 1, skills: [driving], target: [0, 20], priority: low,
     release: [completed:T1, completed:T2]}
