"""A setting is written once and crosses every layer whole: the commands' options are generated from the
settings dataclasses (evograsp.commands.options), their defaults are the settings', and an option changes
what runs — not only what is recorded (``--evolution-top-k 1``: every round prefers at most one grasp)."""

from __future__ import annotations

import dataclasses
import functools
import json
import sys
from pathlib import Path

import pytest
import typer
import typer.main

sys.path.insert(0, str(Path(__file__).parent))

from evograsp.evolution.config import EvolveConfig
from evograsp.sampling.defaults import SAMPLING


def _params(command: str) -> dict:
    from evograsp.cli import _register, app

    _register()
    return {p.name: p for p in typer.main.get_command(app).commands[command].params}


def _evolve_fields() -> dict[str, str]:
    from evograsp.commands.evolve_cmd import EVOLVE_FIELDS

    return {("no_guidance" if f == "guided" else f): f for f in EVOLVE_FIELDS}


def _bench_fields() -> dict[str, str]:
    from evograsp.commands.bench_cmd import BENCH_FIELDS

    return {f"evolution_{f}": f for f in BENCH_FIELDS}


#: command → (its config, {option parameter: config field}); a "no_" option is its field's opposite
#: (train ↔ training.config.PRESETS: tests/test_training.py)
COMMANDS = {
    "evolve": (EvolveConfig(), _evolve_fields),
    "bench": (EvolveConfig(), _bench_fields),
    "grasp": (
        SAMPLING,
        lambda: {
            "steps": "steps",
            "no_guidance": "guided",
            "solver": "solver",
            "refine": "refine_steps",
            "ranking": "ranking",
        },
    ),
}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_option_default_is_its_configs_field(command):
    cfg, mapping = COMMANDS[command]
    params, fields = _params(command), mapping()
    assert set(fields) <= set(params), set(fields) - set(params)
    for option, field in fields.items():
        want = getattr(cfg, field)
        assert params[option].default == ((not want) if option.startswith("no_") else want), option
    if isinstance(cfg, EvolveConfig):  # every generated option says what its field's help says
        helps = {f.name: f.metadata["help"] for f in dataclasses.fields(EvolveConfig)}
        for option, field in fields.items():
            assert helps[field] in params[option].help, option


def test_every_evolve_config_field_has_a_help():
    assert all(f.metadata.get("help") for f in dataclasses.fields(EvolveConfig))


def test_generated_options_keep_their_spellings_and_build_the_config():
    """The helper on a toy config: names, prefix, a bool flag of its own name only, a negated flag, a bound,
    and the command gets the built object (validated by the dataclass, before its body runs)."""
    from typer.testing import CliRunner

    from evograsp.commands.options import config_options

    @dataclasses.dataclass(frozen=True)
    class Toy:
        top_k: int = dataclasses.field(default=3, metadata={"help": "how many", "min": 1})
        table: bool = dataclasses.field(default=False, metadata={"help": "a table"})
        guided: bool = dataclasses.field(default=True, metadata={"help": "guidance"})
        ratio: float | None = dataclasses.field(default=None, metadata={"help": "a ratio"})

        def __post_init__(self):
            if self.top_k > 10:
                raise ValueError("too many")

    got = []

    @config_options(Toy, ("top_k", "table", "guided", "ratio"), prefix="toy-", negated={"guided": "--no-guidance"})
    def cmd(name: str = typer.Option("x", "--name"), cfg: Toy = None) -> None:
        got.append((name, cfg))

    app = typer.Typer()
    app.command()(cmd)
    app.command("other")(lambda: None)  # two commands: the one above is a sub-command, as in evograsp
    runner = CliRunner()
    res = runner.invoke(app, ["cmd", "--toy-top-k", "5", "--toy-table", "--no-guidance", "--toy-ratio", "0.5"])
    assert res.exit_code == 0, res.output
    assert got == [("x", Toy(top_k=5, table=True, guided=False, ratio=0.5))]
    assert runner.invoke(app, ["cmd"]).exit_code == 0 and got[-1] == ("x", Toy())
    assert runner.invoke(app, ["cmd", "--toy-top-k", "0"]).exit_code == 2  # the bound of metadata["min"]
    assert runner.invoke(app, ["cmd", "--no-toy-table"]).exit_code == 2  # a flag of its own name only
    with pytest.raises(ValueError, match="too many"):  # the dataclass checks the values
        runner.invoke(app, ["cmd", "--toy-top-k", "11"], catch_exceptions=False)
    with pytest.raises(TypeError, match="no field"):
        config_options(Toy, ("depth",))
    Plain = dataclasses.make_dataclass("Plain", [("n", int, dataclasses.field(default=1))], frozen=True)
    with pytest.raises(TypeError, match="metadata"):
        config_options(Plain, ("n",))


def test_the_generated_options_import_no_torch():
    import subprocess

    code = (
        "import sys, typer, typer.main\n"
        "from evograsp.commands import bench_cmd, evolve_cmd\n"
        "app = typer.Typer()\n"
        "evolve_cmd.register(app)\n"
        "bench_cmd.register(app)\n"
        "typer.main.get_command(app)\n"
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False"]


@pytest.fixture
def tiny_bench(tmp_path, monkeypatch):
    """``evograsp bench --quick --only hyper`` on tiny models, one primitive object, one grid row and a
    judge under which every grasp holds (a batch's preferred count is then exactly the source's top k)."""
    import evograsp.sim
    from evograsp.benchmarks import hyper, suite
    from evograsp.objects import load_object
    from tiny import judged, tiny_model, write_meshes

    tiny_model("teacher").save_pretrained(tmp_path / "teacher")
    tiny_model("consistency", seed=1).save_pretrained(tmp_path / "cm")
    objs = [load_object(p) for p in write_meshes(tmp_path / "meshes")[:1]]
    monkeypatch.setattr(suite, "multidex_test_objects", lambda root, limit: objs)
    monkeypatch.setattr(
        hyper, "hyperparameter_table", functools.partial(hyper.hyperparameter_table, grid=((2, 0.1, 1),))
    )
    monkeypatch.setattr(evograsp.sim, "evaluate_object", lambda obj, poses, **kw: judged(len(poses)))
    monkeypatch.chdir(tmp_path)  # no bench/checkpoints here
    return [
        "bench",
        "--quick",
        "--only",
        "hyper",
        "--workers",
        "1",
        "--teacher",
        str(tmp_path / "teacher"),
        "--cm",
        str(tmp_path / "cm"),
        "--out",
        str(tmp_path / "results"),
    ]


def _round_records(folder: Path) -> list[dict]:
    lines = [json.loads(x) for log in sorted(folder.rglob("evolve.jsonl")) for x in log.read_text().splitlines()]
    return [r for r in lines if r["round"] > 0]


def test_bench_evolution_options_reach_the_hyper_benchmarks_source_and_its_recorded_config(tiny_bench, tmp_path):
    from evograsp.cli import main

    args = ["--evolution-top-k", "1", "--evolution-labels", "top-k", "--evolution-mode", "dataset"]
    assert main([*tiny_bench, *args]) == 0
    rounds = _round_records(tmp_path / "results" / "hyper")
    assert rounds and all(r["preferred"] <= 1 for r in rounds)  # what ran: the source's top k is the option's
    assert all(r["preferred"] == 1 for r in rounds)  # every grasp holds: exactly one preferred
    stored = json.loads((tmp_path / "results" / "hyperparameters.json").read_text())
    assert (stored["config"]["top_k"], stored["config"]["labels"]) == (1, "top-k")
    assert stored["config"]["mode"] == "dataset"  # the mode used, inside the config
    assert [p.name for p in (tmp_path / "results" / "hyper" / "K2_beta0.1_nft1").iterdir()] == ["dataset"]


def test_evolve_mode_and_top_k_options_are_the_recorded_and_used_config(tmp_path, monkeypatch):
    import evograsp.sim
    from evograsp.cli import main
    from evograsp.jsonio import read_json
    from tiny import judged, tiny_model, write_meshes

    tiny_model("consistency").save_pretrained(tmp_path / "cm")
    mesh = write_meshes(tmp_path / "meshes")[0]
    monkeypatch.setattr(evograsp.sim, "evaluate_object", lambda obj, poses, **kw: judged(len(poses)))
    args = ["evolve", "--mesh", str(mesh), "--model", str(tmp_path / "cm"), "--rounds", "1", "--num", "4"]
    args += ["--steps", "2", "--project", "0", "--no-eval", "--top-k", "1", "--labels", "top-k"]
    assert main([*args, "--mode", "dataset", "--no-guidance", "--out", str(tmp_path / "run")]) == 0
    cfg = read_json(tmp_path / "run" / "evolve_config.json")
    assert (cfg["mode"], cfg["top_k"], cfg["labels"], cfg["guided"]) == ("dataset", 1, "top-k", False)
    rounds = _round_records(tmp_path / "run")
    assert rounds and all(r["preferred"] == 1 for r in rounds)


def test_every_commands_help_loads_neither_torch_nor_mujoco():
    """``evograsp --help`` and every command's option defaults are read without the heavy libraries: a
    command imports them inside its body, once it runs."""
    import subprocess

    code = (
        "import sys, typer.main\n"
        "from evograsp import cli\n"
        "cli._register()\n"
        "typer.main.get_command(cli.app)\n"
        "print('torch' in sys.modules, 'mujoco' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


def test_data_synth_option_defaults_are_the_data_engines_settings():
    import typer.main

    from evograsp.commands.data_cmd import data_app
    from evograsp.synth.config import SynthConfig

    params = {p.name: p.default for p in typer.main.get_command(data_app).commands["synth"].params}
    cfg = SynthConfig()
    for name in ("num", "steps", "optimizer_steps", "seed", "hand"):
        assert params[name] == getattr(cfg, name), name
    assert tuple(params["proposer"]) == cfg.proposers
