# Comprehensive experiment, distributed MRS (Sec. 8.5): every robot is ST and may run the auction.
# Thesis Chapter 8 (Tables 8.1 and 8.2). Positions in inches, speeds in inches per second.
name: ch8-distributed
threshold: 0.05
cpts: thesis-as-run   # the tables the thesis's code ran with (docs/reproducing.md §2.2)
map:
  bounds: [[-30, -30], [30, 30]]   # a known open area
system: distributed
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
  - {id: T5, robots: 2, skills: [driving], target: [20, -20], priority: low,
     release: [completed:T1, completed:T2, completed:T3, completed:T4]}
  - {id: T6, robots: 1, skills: [driving], target: [0, 20], priority: low,
     release: [completed:T1, completed:T2, completed:T3, completed:T4]}
