"""A campaign's dataset in pandas: detection rates, delays and false alarms per fault type.

    fdi campaign run small --out out/small       # or any campaign's dataset folder
    python examples/dataset_pandas.py out/small

Every run of a dataset is a row of its manifest (a pandas DataFrame): its labels
(``kind``, ``fault_type``, ``fault_joint``, ``fault_size``, ...) and its metrics
flattened as ``metric_...`` columns; the arrays of one run load with ``ds.load``.
"""

from __future__ import annotations

import argparse

import pandas as pd

import fdi.datasets


def main() -> None:
    """Print the tables of the dataset given on the command line."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dataset", help="a dataset folder (from `fdi campaign run`)")
    args = p.parse_args()

    ds = fdi.datasets.open(args.dataset)
    m = ds.manifest
    ok = m[m["status"] == "ok"]
    faulty = ok[ok["kind"] == "fault"]
    # per fault type: the share of runs detected within the deadline, and the median delay
    table = faulty.groupby("fault_type").agg(
        runs=("run_id", "size"),
        detected=("metric_diagnosis_in_time", lambda s: s.astype("boolean").mean()),
        median_delay_s=("metric_diagnosis_delay", "median"),
    )
    print(table.to_string(float_format=lambda x: f"{x:.3f}"))

    healthy = ok[ok["kind"] == "nominal"]
    alarms = healthy["metric_false_alarms_count"].sum()
    hours = healthy["metric_false_alarms_fault_free_s"].sum() / 3600.0
    print(f"fault-free: {int(alarms)} false alarms in {hours:.4f} h of {len(healthy)} runs")

    # one run's arrays: the momentum residual around its fault's onset
    if len(faulty):
        row = faulty.iloc[0]
        run = ds.load(row["run_id"])
        around = (run.t >= row["fault_onset_s"] - 0.05) & (run.t <= row["fault_onset_s"] + 0.05)
        names = run.metadata["joint_names"]
        frame = pd.DataFrame(run.residual[around], index=run.t[around], columns=names)
        print(f"{row['run_id']}: momentum residual around the onset, N·m")
        print(frame.describe().loc[["mean", "max"]].to_string(float_format=lambda x: f"{x:.4f}"))


if __name__ == "__main__":
    main()
