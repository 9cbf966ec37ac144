"""The `em-mes` command (also `python -m em_mes`): one verb per tool.

    em-mes run SCENARIO.json [--cycles N] [--strict] [--fmus DIR]   one run through the fmpy master
    em-mes experiment [SCENARIO.json] [--out DIR]                   the paper's experiment (the main job)
    em-mes ssp SCENARIO.json [-o FILE] [--step-size H]               the loop as an SSP file for the engines
    em-mes engine ENGINE FILE.ssp --step-size H [--cycles N]        that SSP in libcosim, ecos or fmpy
    em-mes step-study [--draws N] [--cycles N]                      the communication step, measured
    em-mes safeguard-study [--draws N]                              the safeguard modes over the campaign draws
    em-mes campaign SCENARIO.json [--draws N] [--scheduler ADDR]    robustness campaign on Dask
    em-mes campaign-plot CAMPAIGN.csv [PNG]                         its figure
    em-mes learner-bench [--draws N] [--cycles N]                   the learners against their peers
    em-mes plant-demo [--fmu FMU]                                   the plant FMU alone
    em-mes bench SCENARIO.json --cycles N --step-size H             the fmpy phase of native-master bench

`em-mes VERB --help` prints a verb's options.
"""

from __future__ import annotations

import importlib
import sys

VERBS = {
    "run": "em_mes.master",
    "experiment": "em_mes.experiment",
    "ssp": "em_mes.ssp",
    "engine": "em_mes.engines",
    "step-study": "em_mes.step_study",
    "safeguard-study": "em_mes.safeguard_study",
    "campaign": "em_mes.campaign",
    "campaign-plot": "em_mes.campaign_plot",
    "learner-bench": "em_mes.learner_bench",
    "plant-demo": "em_mes.plant_demo",
    "bench": "em_mes.bench",
}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(__doc__)
        return 0 if argv else 2
    verb, rest = argv[0], argv[1:]
    if verb not in VERBS:
        print(f"em-mes: unknown command '{verb}' ({', '.join(VERBS)})", file=sys.stderr)
        return 2
    # Each verb's module is imported only when used: its optional dependencies stay optional.
    module = importlib.import_module(VERBS[verb])
    from .fmu import FmuCallError, StrictViolation

    try:
        result = module.main(rest)
    except (FileNotFoundError, FmuCallError, StrictViolation, ValueError) as e:
        print(f"em-mes {verb}: {e}", file=sys.stderr)
        return 1
    return int(result or 0)


if __name__ == "__main__":
    raise SystemExit(main())
