"""``rocsafe-dbn fit``: learn CPDs of a declared model from logged searches."""

from __future__ import annotations

import argparse

from rocsafe_dbn import _json as strict_json
from rocsafe_dbn.cli._help import HelpFormatter, examples


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "fit",
        formatter_class=HelpFormatter,
        epilog=examples(
            "rocsafe-dbn simulate --strategy saccadic --runs 50 --no-store --log-readings logs.csv "
            "--log-runs 50",
            "python -c \"from rocsafe_dbn.models import search_model; "
            "search_model(10, 10, fpr=0.3, fnr=0.3).save('model.json')\"   # a model to fit",
            "rocsafe-dbn fit model.json logs.csv --learn SensorReading -o fitted.json",
            "rocsafe-dbn fit battery.json flights.csv --learn Charge -o fitted.json   # a drain",
        ),
        help="learn CPDs (e.g. a sensor's fpr/fnr) of a declared model from logged searches",
        description="Read a declared search model (JSON, as written by TwoTBN.save) and a CSV of "
                    "logged searches (run, step, cell, reading[, agent, other observed "
                    "variables]); estimate the CPDs named by --learn and write the fitted model. "
                    "When the log gives every variable those CPDs read (the target's cell too) the "
                    "estimate is the closed-form one of complete data; otherwise EM, with the "
                    "target hidden. For a battery charge variable (--learn Charge of a model "
                    "from battery_charge_model) LOGS.csv is a flight log instead (sortie, leg, "
                    "flight_s, hover_s, charge_s) and the drain's rate and noise are fitted in "
                    "closed form.",
    )
    parser.add_argument("model", metavar="MODEL.json", help="declared model (TwoTBN.save)")
    parser.add_argument("logs", metavar="LOGS.csv",
                        help="logged searches (or a flight log, for a battery charge)")
    parser.add_argument("--learn", action="append", required=True, metavar="VARIABLE",
                        help="variable whose CPD to learn (repeatable)")
    parser.add_argument("-o", "--output", required=True, metavar="FITTED.json",
                        help="where to write the fitted model")
    parser.add_argument("--tolerance", type=float, default=1e-8,
                        help="EM stops when the log-likelihood rises by less than this times "
                             "its magnitude (default 1e-8)")
    parser.add_argument("--max-iterations", type=int, default=200,
                        help="most EM iterations (default 200)")
    parser.add_argument("--pseudo-count", type=float, default=0.0,
                        help="Dirichlet pseudo-count (default 0: maximum likelihood)")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON document (and no progress bar)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rocsafe_dbn.inference.lowering import LoweredModel
    from rocsafe_dbn.learning import fit_complete, fit_em, read_search_log
    from rocsafe_dbn.models import TwoTBN
    from rocsafe_dbn.models.variables import split_reference

    if args.max_iterations < 1:
        raise ValueError(f"--max-iterations must be a positive integer, got {args.max_iterations}")
    if not args.tolerance >= 0:
        raise ValueError(f"--tolerance must be >= 0, got {args.tolerance}")
    if not args.pseudo_count >= 0:
        raise ValueError(f"--pseudo-count must be >= 0, got {args.pseudo_count}")
    model = TwoTBN.load(args.model)
    for name in args.learn:
        model.variable(name)
    if any(model.transition_cpd(n).kind == "battery_charge" for n in args.learn):
        return _fit_drain(args, model)
    logs = read_search_log(args.logs, model, progress=not args.json)
    families = {split_reference(p)[0] for n in args.learn
                for p in (n, *model.transition_cpd(n).parents)}
    known = set(LoweredModel(model).known)  # filled in from the actions
    complete = all(name in known or (name in t.values and (t.values[name][1:] >= 0).all())
                   for t in logs for name in families)
    report: dict = {"sequences": len(logs), "readings": int(sum(t.steps for t in logs)),
                    "method": "complete" if complete else "em"}
    if complete:
        fitted = fit_complete(model, logs, args.learn, pseudo_count=args.pseudo_count)
    else:
        result = fit_em(model, logs, args.learn, tolerance=args.tolerance,
                        max_iterations=args.max_iterations, pseudo_count=args.pseudo_count)
        fitted = result.model
        report.update(iterations=result.iterations, converged=result.converged,
                      log_likelihood=result.log_likelihoods[-1],
                      log_likelihoods=list(result.log_likelihoods))
    report["learned"] = {n: {k: v for k, v in fitted.transition_cpd(n).parameters().items()
                             if k in ("fpr", "fnr")} or {"kind": fitted.transition_cpd(n).kind}
                         for n in args.learn}
    fitted.save(args.output)
    if args.json:
        print(strict_json.dumps(report))
        return 0
    print(f"{report['sequences']} logged searches, {report['readings']} readings; "
          f"{'complete data (closed form)' if complete else 'EM, the target hidden'}")
    if not complete:
        state = "converged" if report["converged"] else "stopped at the iteration cap"
        print(f"  {report['iterations']} iterations ({state}), log-likelihood "
              f"{report['log_likelihoods'][0]:.4f} -> {report['log_likelihood']:.4f}")
    for name, values in report["learned"].items():
        shown = ", ".join(f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}"
                          for k, v in values.items())
        print(f"  {name}: {shown}")
    print(f"fitted model written to {args.output}")
    return 0


def _fit_drain(args: argparse.Namespace, model) -> int:
    """``--learn Charge`` (a battery charge CPD): the drain's closed form from a flight log."""
    from rocsafe_dbn.learning.drain import fit_drain_model, read_flight_log

    kinds = {n: model.transition_cpd(n).kind for n in args.learn}
    if set(kinds.values()) != {"battery_charge"}:
        raise ValueError(f"--learn {' '.join(args.learn)}: a flight log fits battery charges only; "
                         f"learn the others from a logged search apart (kinds: {kinds})")
    fitted, fit = fit_drain_model(model, read_flight_log(args.logs), args.learn)
    report = {"sorties": fit.sorties, "legs": fit.legs, "air_time_s": fit.air_s,
              "method": "closed form (drain)",
              "learned": {n: {"rate": fit.drain.rate, "rate_se": fit.rate_se,
                              "noise": fit.drain.noise} for n in args.learn}}
    fitted.save(args.output)
    if args.json:
        print(strict_json.dumps(report))
        return 0
    print(f"{fit.sorties} logged sorties, {fit.legs} legs, {fit.air_s:.6g} s of air time; "
          "the drain's closed form")
    for name in args.learn:
        print(f"  {name}: rate = {fit.drain.rate:.6g} +/- {fit.rate_se:.2g} s of charge per s of "
              f"air time, noise = {fit.drain.noise:.6g} s per sqrt(s)")
    print(f"fitted model written to {args.output}")
    return 0
