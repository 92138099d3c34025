"""Draws docs/sampling/rmse.png from the CSV examples/sampling.rs writes: RMSE against spp, log-log, one panel per
case (analytic integrand or scene), one line per sampler, with the reference's noise floor where it has one."""
import csv
import sys
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

src, dst = sys.argv[1], sys.argv[2]
data = defaultdict(lambda: defaultdict(list))
floors = {}
with open(src) as f:
    for row in csv.DictReader(f):
        data[row["case"]][row["sampler"]].append((int(row["spp"]), float(row["rmse"])))
        if float(row["floor"]) > 0:
            floors[row["case"]] = float(row["floor"])
cases = list(data)
fig, axes = plt.subplots(1, len(cases), figsize=(3.2 * len(cases), 3.2), squeeze=False)
for ax, case in zip(axes[0], cases):
    for sampler, points in data[case].items():
        points = [(s, r) for s, r in points if r > 0]
        ax.loglog([s for s, _ in points], [r for _, r in points], marker="o", label=sampler)
    if case in floors:
        ax.axhline(floors[case], color="grey", linestyle=":", label="reference floor")
    ax.set_title(case)
    ax.set_xlabel("spp")
    ax.grid(True, which="both", alpha=0.3)
axes[0][0].set_ylabel("RMSE")
axes[0][0].legend(fontsize=7)
fig.tight_layout()
fig.savefig(dst, dpi=110)
print(f"wrote {dst}")
