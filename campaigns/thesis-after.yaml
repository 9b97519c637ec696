# The study's second half: fresh missions (seeds 1000-1029), the expert tables against the
# tables learned from the first half's attempts: 30 EM updates (campaigns/thesis-learned.yaml,
#   bnmrta train results/thesis/attempts.parquet --augment facts --max-iter 30 --out campaigns/thesis-learned.yaml)
# and the count that predicts held-out missions best (campaigns/thesis-held-out.yaml,
#   bnmrta train results/thesis/attempts.parquet --augment facts --holdout 5 --out campaigns/thesis-held-out.yaml).
#   bnmrta evaluate campaigns/thesis-after.yaml --out results/thesis-after
name: thesis-after
seed: 1000
missions: 30
max_processes: 60
families:
  - family: search_rescue
  - family: warehouse
policies:
  - {allocation: exact, rates: networks, tables: expert}
  - {allocation: exact, rates: networks, tables: thesis-learned.yaml}
  - {allocation: exact, rates: networks, tables: thesis-held-out.yaml}
  - {allocation: exact, rates: cost}
