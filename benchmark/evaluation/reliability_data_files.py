"""Reliability probes of malformed data files: scenarios, users, personas, intents,
protocols and play scripts that are broken, misspelt or hostile (each error must name the
file and the field).
"""

from __future__ import annotations

from acord_bench.evaluation.reliability import Probe
from acord_bench.evaluation.reliability_checks import file_holds
from acord_bench.evaluation.reliability_kit import (
    FILES,
    Setup,
    argv,
    chain,
    episode_of,
    err,
    files,
    line,
    ok,
    scenario_file,
    write,
)
from acord_bench.evaluation.reliability_sources import LINE


def _user(body: str) -> Setup:
    return files(u_dot_toml=body)


def data_files() -> list[Probe]:
    s = FILES
    sc = episode_of("$S/s.toml")
    user = episode_of("house", "$S/u.toml")
    proto = argv(
        "episode --controller tracer --scenario house --protocol $S/p.toml", "--out $S/out"
    )
    return [
        err(
            s,
            "scenario: unknown field",
            sc,
            "s.toml: field 'task.wobble': unknown field",
            setup=scenario_file("max_steps = 1800", "max_steps = 1800\nwobble = 1"),
        ),
        err(
            s,
            "scenario: table name misspelt",
            sc,
            "field 'shape_': unknown table 'shape_'; did you mean 'shape'?",
            setup=scenario_file("[shape]\nclosed = false", "[shape_]\nclosed = false"),
        ),
        err(
            s,
            "scenario: table missing",
            sc,
            "field 'shape': missing",
            setup=scenario_file(
                "[shape]\nclosed = false\n",
                "",
                base=LINE.replace("points_mm = [[-30, 0], [30, 0]]\n", ""),
            ),
        ),
        err(
            s,
            "scenario: points not a list",
            sc,
            "field 'shape.points_mm'",
            setup=write({"s.toml": LINE.replace("[[-30, 0], [30, 0]]", "3")}),
        ),
        err(
            s,
            "scenario: one point",
            sc,
            "field 'shape.points_mm'",
            setup=write({"s.toml": LINE.replace("[[-30, 0], [30, 0]]", "[[0, 0]]")}),
        ),
        err(
            s,
            "scenario: 150,000 points",
            sc,
            "field 'shape.points_mm': holds 150,000 points, more than the 100,000",
            setup=write(
                {
                    "s.toml": LINE.replace(
                        "[[-30, 0], [30, 0]]",
                        "["
                        + ", ".join(f"[{i % 60 - 30}, {i // 60 % 60 - 30}]" for i in range(150_000))
                        + "]",
                    )
                }
            ),
        ),
        err(
            s,
            "scenario: a 20 MB file",
            sc,
            "bytes, more than the 16,777,216",
            setup=write({"s.toml": LINE + "#" * 20_000_000 + "\n"}),
        ),
        err(
            s,
            "scenario: negative scale",
            sc,
            "field 'placement.scale'",
            setup=scenario_file("scale = 1.0", "scale = -1.0"),
        ),
        err(
            s,
            "scenario: not TOML",
            sc,
            "s.toml: not valid TOML",
            setup=scenario_file("[shape]", "[shape"),
        ),
        err(
            s,
            "scenario: key given twice",
            sc,
            "s.toml: not valid TOML",
            setup=scenario_file("closed = false", "closed = false\nclosed = true"),
        ),
        err(
            s,
            "scenario: empty file",
            sc,
            "s.toml: field 'scenario': missing",
            setup=files(s_dot_toml=""),
        ),
        err(
            s,
            "scenario: binary file",
            sc,
            "s.toml: cannot be read",
            setup=files(s_dot_toml=b"\xff\xfe\x00garbage"),
        ),
        err(
            s,
            "scenario: a folder",
            episode_of("$S/sc"),
            "sc",
            setup=lambda sb: (sb.s / "sc").mkdir() and None,
        ),
        err(
            s,
            "scenario: zero-width space in name",
            sc,
            "field 'scenario.name': must be visible text",
            setup=scenario_file('name = "house"', 'name = "ho\\u200buse"'),
        ),
        err(
            s,
            "scenario: NUL in name",
            sc,
            "field 'scenario.name'",
            setup=scenario_file('name = "house"', 'name = "ho\\u0000use"'),
        ),
        err(
            s,
            "scenario: right-to-left override in name",
            sc,
            "field 'scenario.name'",
            setup=scenario_file('name = "house"', 'name = "evil\\u202egnp.exe"'),
        ),
        err(
            s,
            "scenario: newline in name",
            sc,
            "field 'scenario.name'",
            setup=scenario_file('name = "house"', 'name = "two\\nlines"'),
        ),
        err(
            s,
            "scenario: string for a number",
            sc,
            "field 'task.max_steps'",
            setup=scenario_file("max_steps = 1800", 'max_steps = "1800"'),
        ),
        err(
            s,
            "user: persona typo",
            user,
            "u.toml: field 'user.persona': unknown persona 'carefull'. Did you mean 'careful'",
            setup=_user('[user]\nname = "u"\npersona = "carefull"\nintent = "steady"\n'),
        ),
        err(
            s,
            "user: intent unknown",
            user,
            "field 'user.intent'",
            setup=_user('[user]\nname = "u"\npersona = "careful"\nintent = "nope"\n'),
        ),
        err(
            s,
            "user: unknown field",
            user,
            "field 'user.colour'",
            setup=_user(
                '[user]\nname = "u"\npersona = "careful"\nintent = "steady"\ncolour = "red"\n'
            ),
        ),
        ok(
            s,
            "user: name left out",
            user,
            "exit 0; the user takes its file's name",
            file_holds("out/scores.json", '"user": "u"'),
            setup=_user('[user]\npersona = "careful"\nintent = "steady"\n'),
        ),
        err(
            s,
            "user: persona named and inline",
            user,
            "persona",
            setup=_user(
                '[user]\nname = "u"\npersona = "careful"\nintent = "steady"\n'
                '[persona]\nbase = "careful"\n'
            ),
        ),
        err(
            s,
            "persona: noise out of range",
            user,
            "u.toml: field 'persona.perception_noise': must be between 0 and 1",
            setup=_user(
                '[user]\nname = "u"\nintent = "steady"\n[persona]\nbase = "careful"\n'
                "perception_noise = -1.0\n"
            ),
        ),
        err(
            s,
            "persona: NaN delay",
            user,
            "field 'persona.effective_delay_s'",
            setup=_user(
                '[user]\nname = "u"\nintent = "steady"\n[persona]\nbase = "careful"\n'
                "effective_delay_s = nan\n"
            ),
        ),
        err(
            s,
            "persona: unknown field",
            user,
            "field 'persona.wobble'",
            setup=_user(
                '[user]\nname = "u"\nintent = "steady"\n[persona]\nbase = "careful"\nwobble = 1.0\n'
            ),
        ),
        err(
            s,
            "persona: unknown base",
            user,
            "Did you mean 'careful'",
            setup=_user('[user]\nname = "u"\nintent = "steady"\n[persona]\nbase = "carful"\n'),
        ),
        err(
            s,
            "intent: style typo",
            user,
            "i.toml: field 'intent.steps[0].style': unknown "
            "style 'medium-uprigt'. Did you mean 'medium-upright'",
            setup=files(
                u_dot_toml='[user]\nname = "u"\npersona = "careful"\nintent = "i.toml"\n',
                i_dot_toml='[intent]\nname = "i"\nkind = "steps"\nsteps = [{ at = 0.0, '
                'style = "medium-uprigt" }]\n',
            ),
        ),
        err(
            s,
            "intent: unknown kind",
            user,
            "field 'intent.kind'",
            setup=_user(
                '[user]\nname = "u"\npersona = "careful"\n[intent]\nname = "i"\n'
                'kind = "telepathy"\n'
            ),
        ),
        err(
            s,
            "intent: step past the path",
            user,
            "field 'intent.steps[1].at'",
            setup=_user(
                '[user]\nname = "u"\npersona = "careful"\n[intent]\nname = "i"\n'
                'kind = "steps"\nsteps = [{ at = 0.0, style = "medium-upright" }, '
                '{ at = 1.5, style = "heavy-upright" }]\n'
            ),
        ),
        err(
            s,
            "intent: file missing",
            user,
            "i.toml",
            setup=_user('[user]\nname = "u"\npersona = "careful"\nintent = "i.toml"\n'),
        ),
        err(
            s,
            "protocol: unknown xy",
            proto,
            "p.toml: field 'protocol.xy': must be one of",
            setup=files(p_dot_toml='[protocol]\nname = "p"\nxy = "sideways"\n'),
        ),
        err(
            s,
            "protocol: zero speed",
            proto,
            "field 'protocol.reference_speed_mm_s'",
            setup=files(
                p_dot_toml='[protocol]\nname = "p"\nxy = "reference"\nreference_speed_mm_s = 0.0\n'
            ),
        ),
        *(
            err(
                s,
                f"protocol: reference speed {speed} mm/s",
                proto,
                "field 'protocol.reference_speed_mm_s'",
                setup=files(
                    p_dot_toml='[protocol]\nname = "p"\nxy = "reference"\n'
                    f"reference_speed_mm_s = {speed}\n"
                ),
            )
            for speed in ("1e-6", "81.0")
        ),
        err(
            s,
            "protocol: dynamics on the kinematic arm",
            proto,
            "field 'protocol.dynamics': is for arm = \"dynamic\" only",
            setup=files(
                p_dot_toml='[protocol]\nname = "p"\nxy = "reference"\n'
                "[protocol.dynamics]\nphysics_hz = 240.0\n"
            ),
        ),
        err(
            s,
            "protocol: unknown arm",
            proto,
            "field 'protocol.arm'",
            setup=files(p_dot_toml='[protocol]\nname = "p"\nxy = "reference"\narm = "rubber"\n'),
        ),
        err(
            s,
            "protocol: control character in name",
            proto,
            "field 'protocol.name'",
            setup=files(p_dot_toml='[protocol]\nname = "p\\u001b[2J"\nxy = "reference"\n'),
        ),
        err(
            s,
            "play script: NaN keyframe",
            argv(
                "play --controller acord --scenario $S/line.toml --direct",
                "--script $S/bad.toml --no-questions --speed max --out $S/out",
            ),
            "field 'keyframes[0][1]'",
            setup=chain(line, files(bad_dot_toml="keyframes = [[0.0, nan, 0.5]]\n")),
        ),
        err(
            s,
            "play script: time backwards",
            argv(
                "play --controller acord --scenario $S/line.toml --direct",
                "--script $S/bad.toml --no-questions --speed max --out $S/out",
            ),
            "field 'keyframes[1][0]'",
            setup=chain(
                line, files(bad_dot_toml="keyframes = [[1.0, 0.5, 0.5], [0.5, 0.5, 0.5]]\n")
            ),
        ),
    ]
