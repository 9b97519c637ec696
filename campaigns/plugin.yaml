# docs/evaluation.md's worked example: a researcher's allocator and rate model (the module
# tests/evaluation/plugins.py, imported by path) against the thesis's method, same missions.
#   bnmrta evaluate campaigns/plugin.yaml --out results/plugin      (from the repository root)
name: plugin
seed: 0
missions: 4
max_processes: 60
families:
  - family: search_rescue
  - family: warehouse
policies:
  - {allocation: exact, rates: networks, tables: expert}
  - {name: fewest-options-first, allocation: "tests.evaluation.plugins:solve",
     rates: "tests.evaluation.plugins:model", tables: expert}
