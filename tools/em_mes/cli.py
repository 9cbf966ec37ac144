"""The `em-mes` command (also `python -m em_mes`): one verb per tool.

    em-mes run SCENARIO.json [--cycles N] [--strict] [--fmus DIR]   one run through the fmpy master
    em-mes plot RUN_DIR [-o PNG]                                     a run's Q and gains per cycle
    em-mes experiment [SCENARIO.json] [--large L.json] [--engines]  the paper's experiment (the main job)
    em-mes ssp SCENARIO.json [-o FILE] [--step-size H]               the loop as an SSP file for the engines
    em-mes engine ENGINE FILE.ssp --step-size H [--cycles N]        that SSP in libcosim, ecos or fmpy
    em-mes step-study [--draws N] [--cycles N]                      the communication step, measured
    em-mes safeguard-study [--draws N]                              the safeguard modes over the campaign draws
    em-mes campaign SCENARIO.json [--draws N] [--scheduler ADDR]    robustness campaign on Dask
    em-mes campaign-plot CAMPAIGN.csv [PNG]                         its figure
    em-mes learner-bench [--draws N] [--cycles N]                   the learners against their peers
    em-mes optimum [--c-u C] [--seeds N] [--out FILE]               the true optimum of the integral cost per scenario
    em-mes regret RUNS.json... --optima FILE                         the learners' regret to that optimum
    em-mes plant-demo [--fmu FMU]                                   the plant FMU alone
    em-mes bench SCENARIO.json --cycles N --step-size H             the fmpy phase of native-master bench
    em-mes plain-matrix [--coupling C] [--step-size H] [--jobs N]   a plain fmpy master's matrix vs the reference

`em-mes VERB --help` prints a verb's options. Every verb writes where it runs (or to its --out),
never into the checkout by default. Scenario files: em_mes/scenario.schema.json. A bad argument
or scenario is one line on stderr naming the file and the key, and a non-zero exit.
"""

from __future__ import annotations

import importlib
import subprocess
import sys
import warnings

VERBS = {
    "run": "em_mes.master",
    "plot": "em_mes.plot",
    "experiment": "em_mes.experiment",
    "ssp": "em_mes.ssp",
    "engine": "em_mes.engines",
    "step-study": "em_mes.step_study",
    "safeguard-study": "em_mes.safeguard_study",
    "campaign": "em_mes.campaign",
    "campaign-plot": "em_mes.campaign_plot",
    "learner-bench": "em_mes.learner_bench",
    "optimum": "em_mes.optimum",
    "regret": "em_mes.regret",
    "plant-demo": "em_mes.plant_demo",
    "bench": "em_mes.bench",
    "plain-matrix": "em_mes.plain",
}


def _one_line_warnings(verb: str):
    def show(message, category, filename, lineno, file=None, line=None):
        print(f"em-mes {verb}: warning: {message}", file=sys.stderr if file is None else file)

    return show


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(__doc__)
        return 0 if argv else 2
    verb, rest = argv[0], argv[1:]
    if verb not in VERBS:
        import difflib

        close = difflib.get_close_matches(verb, list(VERBS), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        print(f"em-mes: unknown command '{verb}'{hint} (commands: {', '.join(VERBS)})", file=sys.stderr)
        return 2
    # Each verb's module is imported only when used: its optional dependencies stay optional.
    try:
        module = importlib.import_module(VERBS[verb])
    except ImportError as e:
        print(f"em-mes {verb}: needs {e.name or e} (pip install 'em-mes[...]': see tools/pyproject.toml)",
              file=sys.stderr)
        return 1
    from .fmu import FmuCallError, StrictViolation

    with warnings.catch_warnings():
        warnings.showwarning = _one_line_warnings(verb)
        try:
            result = module.main(rest)
        except (OSError, FmuCallError, StrictViolation, ValueError, KeyError) as e:
            # ScenarioError is a ValueError; a missing file an OSError. KeyError's str is quoted.
            text = e.args[0] if isinstance(e, KeyError) and e.args else str(e)
            print(f"em-mes {verb}: {text}", file=sys.stderr)
            return 1
        except subprocess.CalledProcessError as e:
            tail = (e.stderr or "").strip().splitlines()
            print(f"em-mes {verb}: {e.cmd[0]} failed (exit {e.returncode})" + (f": {tail[-1]}" if tail else ""),
                  file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print(f"em-mes {verb}: interrupted", file=sys.stderr)
            return 130
    return int(result or 0)


if __name__ == "__main__":
    raise SystemExit(main())
