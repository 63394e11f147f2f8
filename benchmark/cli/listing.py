"""``acord-bench list``: the controllers, protocols, scenarios, users and styles there are."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "list", help="list the known controllers, protocols, scenarios, users and styles"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from acord_bench.controllers.registry import available, shadowed
    from acord_bench.protocol import builtin_protocols, load_protocol
    from acord_bench.scenarios.shapes import builtin_scenarios, load_scenario
    from acord_bench.scenarios.styles import load_styles
    from acord_bench.scenarios.users import builtin_users, load_user

    print("controllers:")
    for name, target in available().items():
        print(f"  {name:18s} {target}")
    for name, target in shadowed().items():  # a plug-in's name that a built-in's runs
        print(f"  {'':18s} (entry point {name!r}: {target}, shadowed; run it as {target!r})")
    print("protocols:")
    for name in builtin_protocols():
        proto = load_protocol(name)
        print(f"  {name:18s} x-y: {proto.xy}, {proto.arm} arm")
    print("scenarios:")
    for name in builtin_scenarios():
        print(f"  {name:18s} {load_scenario(name).description}")
    print("users:")
    for name in builtin_users():
        print(f"  {name:18s} {getattr(load_user(name), 'description', '')}")
    print("styles:")
    for s in load_styles().presets:
        print(f"  {s.name:18s} press {s.press_mm:.0f} mm, pitch {s.pitch_deg:.0f} deg")
    return 0
