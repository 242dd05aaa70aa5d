# %% [markdown]
# # formation from Python: simulate, verify, tune, sweep
#
# A notebook in script form (the `# %%` cells open as a notebook in Jupyter with
# jupytext, in VS Code and in Spyder). Run it from the repository's root; the tests
# run it as written (python/tests/test_example.py). Figures go to `FORMATION_OUT`
# (default: the current directory).

# %%
import os
from pathlib import Path

import matplotlib

if "FORMATION_OUT" in os.environ:
    matplotlib.use("Agg")  # no display in the tests
import matplotlib.pyplot as plt

import formation

out = Path(os.environ.get("FORMATION_OUT", "."))

# %% [markdown]
# ## Simulate: one row per (t, robot), the columns of `formation simulate --layout long`

# %%
f = formation.load("examples/fig4.formation")
df = f.simulate()
print(df.attrs["units"])
print(df.attrs["summary_text"])

fig, (paths, errors) = plt.subplots(1, 2, figsize=(11, 4.5))
for robot, run in df.groupby("robot", sort=False):
    paths.plot(run["x"], run["y"], label=robot)
    errors.semilogy(run["t"], abs(run["ye"]) + 1e-16, label=f"{robot} |y_e|")
paths.set(xlabel="x (m)", ylabel="y (m)", title="trajectories", aspect="equal")
errors.set(xlabel="t (s)", ylabel="|y_e| (m)", title="cross-track error")
paths.legend()
errors.legend()
fig.tight_layout()
fig.savefig(out / "quickstart-trajectories.png", dpi=80)

# %% [markdown]
# ## Verify: every claim of the theory, machine-checked on this file

# %%
report = f.verify()
print(report)  # the report `formation verify` prints
claims = report.claims
print(claims[["id", "status", "summary"]].to_string(index=False))
assert report.passed

# %% [markdown]
# ## Tune: gains chosen by certificates G and U, and the tuned copy

# %%
tuning = f.tune()
print(tuning.fragment)
tuned = tuning.apply(f)
final = tuned.simulate(t_end=10.0).groupby("robot").last()[["xe", "ye", "thetae"]]
print(final)

# %% [markdown]
# ## A sweep: how the sampled loop's delay and the gain k1 decide convergence

# %%
sampled = formation.load("examples/etsro-sampled.formation").with_settings(t_end=6.0)
table = formation.sweep(sampled, {"delay": "0:0.004:0.001", "k1": [0.8, 1.2]})
print(table[["delay", "k1", "converged", "tail_error"]].to_string(index=False))

# %% [markdown]
# ## The same sweep on a Dask cluster
#
# Here two workers in this process: the Rust work releases the GIL, so threads run
# side by side. `processes=True` (Dask's default) works the same in a notebook; a
# plain script that starts worker processes needs `if __name__ == "__main__":`.

# %%
from dask.distributed import Client, LocalCluster

with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster, Client(
    cluster
) as client:
    remote = formation.sweep(sampled, {"delay": "0:0.004:0.001", "k1": [0.8, 1.2]}, client=client)
assert remote.equals(table)
print("the cluster's table is the local one")
