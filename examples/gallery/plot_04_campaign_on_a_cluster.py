"""
A campaign on a cluster
=======================

A scale-free verification campaign runs one design on many networks, sizes, initial
conditions and values of ρ, on a Dask cluster, into a store that survives killed workers
and drivers. This page is not run when the site is built (it starts a cluster); run it
yourself, on this machine or against a cluster you have.

Write the campaign file (see the user guide, "Scale-free verification campaigns"):
"""

CAMPAIGN = """
[campaign]
name = "my-campaign"
seed = 2026
[agent]
example = 1
[design]
gains = "paper"
[sweep]
families = ["random_tree", "scale_free"]
sizes = [10, 100, 1000]
seeds = 3
ic_magnitudes = [1, 10]
rho = [0.1, 1.0, 10.0]
[simulation]
t_final = 1e4
tol = 1e-3
"""

# %%
# Run it. Without ``scheduler=`` scalesync starts a ``LocalCluster`` with one worker per
# core; with ``scheduler="tcp://host:8786"`` it uses the cluster there. Scripts that start
# Dask workers need the ``__main__`` guard. Rerunning resumes: stored runs are skipped.
if __name__ == "__main__":
    from pathlib import Path

    from scalesync.campaigns import report, sweep

    Path("campaign.toml").write_text(CAMPAIGN)
    campaign = sweep("campaign.toml", out="results")  # scheduler="tcp://host:8786"
    print(campaign.summary())
    print(report(campaign))  # results/report/report.html, with its figures

# %%
# The same from the command line::
#
#     scalesync sweep campaign.toml --out results/ --scheduler tcp://host:8786
#     scalesync report results/
