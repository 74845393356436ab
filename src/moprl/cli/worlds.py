"""``moprl worlds`` (and ``worlds generate``), ``moprl show`` and ``moprl subtasks
generate``: worlds and their subtask sets."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from moprl.cli.common import (
    EXIT_OK,
    force_option,
    int_in,
    json_flag,
    out_option,
    print_json,
    seed_option,
    table_console,
)

# Lazy imports: the library is imported inside each handler (start-up of the command
# line).


def parser_worlds(sub: Any) -> None:
    """The ``moprl worlds`` command line (list, or ``generate``)."""
    parents = [json_flag()]
    p = sub.add_parser(
        "worlds", parents=parents,
        help="list the built-in worlds, or generate a large one",
        description="List the built-in worlds with their size, rooms, doors "
                    "and obstacles; 'moprl worlds generate' writes a generated "
                    "grid of rooms.")
    p.set_defaults(func=cmd_worlds)
    wsub = p.add_subparsers(dest="subcommand", metavar="SUBCOMMAND")
    g = wsub.add_parser(
        "generate", parents=[json_flag(), force_option()],
        help="generate a grid of rooms joined by doors as a world file",
        description="Write a world of ROWSxCOLS rooms, each joined to its neighbours "
                    "by one door in the middle of their wall, with the start in the "
                    "top-left room and a few labelled goals (g in the bottom-right "
                    "room, then p, y, c, ... in rooms drawn with --seed), and moving "
                    "obstacles in every room. The same arguments give the same file. "
                    "Its subtasks are generated as for any world ('moprl subtasks "
                    "generate'; 1,000 for 10x10).")
    g.add_argument("--rooms", type=dims("rooms"), required=True, metavar="ROWSxCOLS",
                   help="rooms per column and per row, e.g. 10x10")
    g.add_argument("--room-size", type=dims("room size", 3), default=(5, 5),
                   metavar="WxH", help="interior of each room in cells (default 5x5)")
    g.add_argument("--obstacles", type=int_in(0, 1000), default=1, metavar="N",
                   help="moving obstacles per room (default 1)")
    g.add_argument("--goals", type=int_in(0, 8), default=None, metavar="N",
                   help="labelled goals, 0-8, each in its own room but the start's "
                        "(default 4: g, p, y, c; fewer in a world of fewer rooms)")
    g.add_argument("--seed", type=int_in(0, 2**63 - 1), default=0,
                   help="seed of the goals' rooms and cells (default 0)")
    g.add_argument("--name", help="the world's name (default rooms-ROWSxCOLS)")
    g.add_argument("-o", "--output", metavar="FILE",
                   help="write the TOML file here (default: print it)")
    g.set_defaults(func=cmd_worlds_generate)


def dims(what: str, least: int = 1) -> Any:
    """An argparse type: ``AxB`` with whole numbers ``>= least``, as ``(A, B)``."""

    def parse(text: str) -> tuple[int, int]:
        parts = text.lower().split("x")
        try:
            a, b = (int(x) for x in parts)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{what} must look like 10x10, got {text!r}") from None
        if a < least or b < least:
            raise argparse.ArgumentTypeError(f"{what} must be at least {least}x{least}")
        return a, b

    return parse


def cmd_worlds_generate(args: argparse.Namespace) -> int:
    from moprl.errors import MoprlError
    from moprl.io import write_output_text
    from moprl.subtasks import generate
    from moprl.world.generate import generated_world

    rows, cols = args.rooms
    try:
        world = generated_world(rows, cols, args.room_size, obstacles=args.obstacles,
                                goals=args.goals, seed=args.seed, name=args.name)
    except ValueError as exc:
        raise MoprlError(str(exc)) from None
    text = world.to_toml()
    n_subtasks = len(generate(world))
    if args.output:
        write_output_text(args.output, text, args.force)
    if args.json:
        print_json({"name": world.name, "width": world.width, "height": world.height,
                    "rooms": world.num_rooms, "doors": len(world.doors),
                    "obstacles": world.num_obstacles, "atoms": sorted(world.atoms),
                    "subtasks": n_subtasks, "file": args.output,
                    **({} if args.output else {"toml": text})})
    elif args.output:
        print(f"wrote {args.output}: {world.width} x {world.height}, {world.num_rooms} rooms, "
              f"{len(world.doors)} doors, {world.num_obstacles} obstacles, "
              f"{n_subtasks} generated subtasks", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return EXIT_OK


def cmd_worlds(args: argparse.Namespace) -> int:
    from moprl.domains.pointmaze import DESCRIPTIONS as MAZE_DESCRIPTIONS
    from moprl.domains.pointmaze import MAZES
    from moprl.domains.registry import DomainSource, make_domain, named_tasks
    from moprl.domains.rooms import LAYOUT_DESCRIPTIONS, LAYOUTS, RoomsDomain
    from moprl.world import BUILTIN_WORLDS, load_world

    worlds = [load_world(n) for n in BUILTIN_WORLDS]
    domains: list[tuple[Any, RoomsDomain]] = []
    for layout in LAYOUTS.values():
        built = make_domain(DomainSource(layout.name))  # what 'moprl train NAME' trains
        assert isinstance(built, RoomsDomain)
        domains.append((layout, built))
    if args.json:
        print_json({"worlds": [{
            "name": w.name, "width": w.width, "height": w.height, "rooms": list(w.room_labels),
            "doors": len(w.doors), "obstacles": w.num_obstacles, "atoms": sorted(w.atoms),
            "description": w.description} for w in worlds],
            "domains": [{
                "name": layout.name, "kind": "rooms", "rooms": layout.rows * layout.cols,
                "doors": len(layout.doors), "subtasks": len(d.subtasks),
                "atoms": list(d.atoms), "python": f"moprl.domains.rooms.LAYOUTS[{layout.name!r}]",
                "tasks": named_tasks(layout.name),
                "description": LAYOUT_DESCRIPTIONS[layout.name]} for layout, d in domains] + [{
                "name": name, "kind": "pointmaze", "cells": f"{m.width}x{m.height}",
                "places": len(m.places), "subtasks": len(m.corridors()),
                "atoms": sorted(m.labels), "python": f"moprl.domains.pointmaze.MAZES[{name!r}]",
                "tasks": named_tasks(name), "extra": "robotics",
                "description": MAZE_DESCRIPTIONS[name]} for name, m in MAZES.items()]})
        return EXIT_OK
    from rich.markup import escape
    from rich.table import Table

    table = Table(title="built-in worlds")
    for col in ("name", "size", "rooms", "doors", "obstacles", "description"):
        table.add_column(col)
    for w in worlds:
        table.add_row(w.name, f"{w.width}x{w.height}", str(w.num_rooms), str(len(w.doors)),
                      str(w.num_obstacles), w.description)
    console = table_console()
    console.print(table)
    rooms = Table(title="built-in domains (moprl train NAME; Python: moprl.domains.rooms; "
                        "docs/rooms.md)")
    for col in ("name", "rooms", "doors", "subtasks", "description"):
        rooms.add_column(col)
    for layout, d in domains:
        rooms.add_row(layout.name, f"{layout.rows}x{layout.cols}", str(len(layout.doors)),
                      str(len(d.subtasks)), LAYOUT_DESCRIPTIONS[layout.name])
    console.print(rooms)
    mazes = Table(title=escape("built-in PointMaze domains (MuJoCo; needs moprl[robotics]; "
                               "Python: moprl.domains.pointmaze; docs/pointmaze.md)"))
    for col in ("name", "cells", "places", "subtasks", "description"):
        mazes.add_column(col)
    for name, m in MAZES.items():
        mazes.add_row(name, f"{m.width}x{m.height}", str(len(m.places)),
                      str(len(m.corridors())), MAZE_DESCRIPTIONS[name])
    console.print(mazes)
    return EXIT_OK


def parser_show(sub: Any) -> None:
    """The ``moprl show`` command line."""
    parents = [seed_option("seed of the obstacle spawn drawn in the picture (default 0)"),
               out_option("write a picture of the world to this PNG file", metavar="PNG"),
               json_flag(), force_option()]
    p = sub.add_parser(
        "show", parents=parents,
        help="print a world's map and legend, optionally draw it",
        description="Print the ASCII map of WORLD next to its room map, a legend "
                    "of rooms, labelled cells and doors, and with --out draw it "
                    "as a PNG (walls, doors, coloured goals, start, rooms).")
    p.add_argument("world", metavar="WORLD",
                   help="a built-in world name (see 'moprl worlds') or a TOML file")
    p.add_argument("--subtasks", metavar="SET|FILE",
                   help="also list and draw a subtask set (built-in name or TOML file)")
    p.set_defaults(func=cmd_show)


def cmd_show(args: argparse.Namespace) -> int:
    from moprl.world import WorldBatch, load_world
    from moprl.world.render import ROOM_SYMBOLS, describe, plot_world, room_overlay, world_summary

    world = load_world(args.world)
    subtasks = []
    if args.subtasks:
        from moprl.subtasks import load_subtasks

        subtasks = load_subtasks(args.subtasks, world)
    batch = WorldBatch(world, 1, seed=args.seed)
    batch.reset()
    obstacles = batch.obstacles_xy[0]
    if args.out:
        plot_world(world, obstacles=obstacles, out=args.out, force=args.force,
                   subtasks=[(s.start, s.goal) for s in subtasks],
                   title=f"{world.name} (obstacles: one spawn, seed {args.seed})")
    if args.json:
        print_json({**world_summary(world, obstacles),
                     "subtasks": [s.to_dict() for s in subtasks], "png": args.out})
        return EXIT_OK
    overlay = room_overlay(world)
    width = world.width
    print(f"{'map (o = obstacle)':<{width}}   rooms (+ = door)")
    from moprl.world.render import ascii_map

    drawn = ascii_map(world, None, obstacles).split("\n")
    for map_row, room_row in zip(drawn, overlay, strict=True):
        print(f"{map_row}   {room_row}")
    if world.num_rooms > len(ROOM_SYMBOLS):
        print(f"(room symbols repeat every {len(ROOM_SYMBOLS)} rooms: the {world.num_rooms} "
              "rooms are listed below)")
    print()
    print(describe(world))
    if subtasks:
        print(f"\n{len(subtasks)} subtasks:")
        for s in subtasks:
            print(f"  {s.name:<16} {s.start} -> {s.goal}  area {list(s.area)}")
    if args.out:
        print(f"\nwrote {args.out}")
    return EXIT_OK


def parser_subtasks(sub: Any) -> None:
    """The ``moprl subtasks`` command line."""
    p = sub.add_parser("subtasks", help="subtask sets: generate one from a world",
        description="Subtask sets. 'generate' writes one subtask for every "
                    "ordered pair of waypoints (start, doors, labelled cells) "
                    "of each room, with the room's bounding box as area.")
    ssub = p.add_subparsers(dest="subcommand", metavar="SUBCOMMAND", required=True)
    parents = [json_flag(), force_option()]
    g = ssub.add_parser(
        "generate", parents=parents,
        help="generate every waypoint-pair subtask of a world",
        description="Print (or write with -o) the generated subtasks of WORLD "
                    "as a TOML subtask file.")
    g.add_argument("world", metavar="WORLD", help="a built-in world name or a TOML file")
    g.add_argument("-o", "--output", metavar="FILE", help="write the TOML file here")
    g.set_defaults(func=cmd_subtasks_generate)


def cmd_subtasks_generate(args: argparse.Namespace) -> int:
    from moprl.io import write_output_text
    from moprl.subtasks import dumps_subtasks, generate
    from moprl.world import load_world

    world = load_world(args.world)
    subs = generate(world)
    text = dumps_subtasks(subs, world)
    if args.output:
        write_output_text(args.output, text, args.force)
        print(f"wrote {len(subs)} subtasks to {args.output}", file=sys.stderr)
    elif args.json:
        print_json({"world": world.name, "subtasks": [x.to_dict() for x in subs]})
    else:
        sys.stdout.write(text)
    return EXIT_OK
