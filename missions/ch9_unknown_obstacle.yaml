# Search-and-rescue mission (thesis Chapter 9, Tables 9.1 and 9.2). Positions in inches.
# One unknown obstacle (Sec. 9.5): it lies across Robot 2's route to Task 3; the robots find it
# only with their IR range sensors, and the longer route makes Robot 3 take Task 3 over (Table 9.9).
name: ch9-unknown-obstacle
threshold: 0.05
cpts: thesis-as-run   # the tables the thesis's code ran with (docs/reproducing.md §2.2)
system: distributed   # Sec. 9.2.2
seed: 9
map:
  # A wreck of my own design after Sec. 9.1 (Fig. 9.1 is not available): red obstacles 12 x 3 in,
  # blue ones 6 x 3 in, inside the search area roughly x 8-58, y 8-49; the robots start outside it.
  # Safe points (2, 35), (50, 2), (28, 53) and the gathering point (35, 2) lie outside it too.
  # Laid out so that the planner (8-connected grid, 1-inch cells) puts every robot's start-position
  # cost in the bin the printed tables show (Tables 9.3-9.5: all 29 entries), hence the costs:
  # below are also what the planner computes, to within the 3-s bin.
  bounds: [[0, 0], [65, 60]]
  resolution: 1
  obstacles:
    - {min: [45, 11], max: [57, 14]}  # red, 12 x 3
    - {min: [8, 13], max: [11, 25]}   # red, 3 x 12
    - {min: [41, 13], max: [44, 25]}  # red, 3 x 12
    - {min: [12, 20], max: [15, 32]}  # red, 3 x 12
    - {min: [44, 24], max: [56, 27]}  # red, 12 x 3
    - {min: [11, 42], max: [23, 45]}  # red, 12 x 3
    - {min: [24, 44], max: [36, 47]}  # red, 12 x 3
    - {min: [20, 9], max: [23, 15]}   # blue, 3 x 6
    - {min: [35, 9], max: [41, 12]}   # blue, 6 x 3
    - {min: [34, 25], max: [37, 31]}  # blue, 3 x 6
    - {min: [39, 28], max: [42, 34]}  # blue, 3 x 6
    - {min: [35, 35], max: [38, 41]}  # blue, 3 x 6
    - {min: [52, 39], max: [55, 45]}  # blue, 3 x 6
    - {min: [45, 41], max: [48, 47]}  # blue, 3 x 6
    # The unknown obstacle (red, 12 x 3), not on the robots' map: it closes the way to Task 3 from
    # the south. Robot 2's route from its start grows from 35.5 to 54.6 in; Robot 6's cost to
    # Task 7 and Robot 3's from Task 5 to Task 7 grow by 1 and 3 bins, as in Table 9.9.
    - {min: [24, 12], max: [36, 15], known: false}
world: {detect_probability: 1.0, detect_time: 3.0, tick: 0.25}
robots:   # Table 9.2; all ST (one mission), batteries in volts, speeds in in/s
  - {id: R1, type: ST, other_tasks: 0, skills: [driving, camera, sensor], battery: 3.3, position: [10, 5], speed: 2.0}
  - {id: R2, type: ST, other_tasks: 0, skills: [driving, camera, sensor], battery: 3.1, position: [55, 5], speed: 2.0}
  - {id: R3, type: ST, other_tasks: 0, skills: [driving, camera, sensor], battery: 3.2, position: [60, 20], speed: 2.0}
  - {id: R4, type: ST, other_tasks: 0, skills: [driving, arm, sensor], battery: 3.3, position: [20, 50], speed: 2.0}
  - {id: R5, type: ST, other_tasks: 0, skills: [driving, arm, sensor], battery: 3.1, position: [5, 15], speed: 2.0}
  - {id: R6, type: ST, other_tasks: 0, skills: [driving, arm, sensor], battery: 3.2, position: [60, 45], speed: 2.0}
tasks:   # Table 9.1. Detection tasks: drive there and recognise the target within 3 s (Sec. 9.2.3)
  - {id: T1, robots: 1, skills: [driving, camera, sensor], target: [20, 35], work_time: 3, priority: high, release: start}
  - {id: T2, robots: 1, skills: [driving, arm, sensor], target: [20, 35], deliver_to: [2, 35], priority: medium, release: "found:T1"}
  # In the thesis's run no target was found at Task 3's point, so Task 4 was never released (Sec. 9.3).
  - {id: T3, robots: 1, skills: [driving, camera, sensor], target: [31, 20], work_time: 3, priority: high, release: start,
     target_present: false}
  - {id: T4, robots: 1, skills: [driving, arm, sensor], target: [31, 20], deliver_to: [50, 2], priority: medium, release: "found:T3",
     target_present: false}
  - {id: T5, robots: 1, skills: [driving, camera, sensor], target: [45, 35], work_time: 3, priority: high, release: start}
  - {id: T6, robots: 1, skills: [driving, arm, sensor], target: [45, 35], deliver_to: [28, 53], priority: medium, release: "found:T5"}
  # Task 7: every working camera robot retreats to the gathering point (no target there).
  - {id: T7, robots: "all:camera", skills: [driving, camera], target: [35, 2], priority: low, release: start,
     target_present: false}
# No costs: block here. The planner on this map gives every start cost the bin Table 9.3 prints
# (so the first MRTA process is still Table 9.3), and fixed times would hide what this mission is
# about: the unknown obstacle raising Robot 2's cost to Task 3 once it is sensed (costs: times
# are fixed wherever the robot stands, not only at its start).
