# sdfric sweep config/sweep_robust.yaml --out robust.zarr   then   sdfric chart --kind robust --from robust.zarr
# Where is the Table 1 disk at rest with high probability when its Coulomb friction is known to +-30 %
# (uniform) and the command acts 0.3..0.7 sample periods late?  (README, "Sweeps")
config: paper.yaml        # the disk and loop defaults (beside this file, else the package's config/)
point: A                  # nominal sample_period and kp where they are not swept
duration: 3.0             # simulated seconds per draw
draws: 100                # Monte-Carlo draws per cell
seed: 1
axes:                     # the grid: the Zarr dimensions, in this order
  sample_period: {log: [2.0e-4, 3.0e-3], n: 60}
  kp: {linear: [0.01, 0.6], n: 60}
random:                   # drawn for every draw of every cell
  coulomb_friction: {uniform: {low: 7.35e-3, high: 1.365e-2}}
  delay_ratio: {uniform: {low: 0.3, high: 0.7}}
