"""``moprl worlds``, ``moprl show`` and ``moprl subtasks generate``: worlds and their
subtask sets."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from moprl.cli.common import (
    EXIT_OK,
    force_option,
    json_flag,
    out_option,
    print_json,
    seed_option,
    table_console,
)

# Lazy imports: the library is imported inside each handler (start-up of the command
# line).


def parser_worlds(sub: Any) -> None:
    """The ``moprl worlds`` command line."""
    parents = [json_flag()]
    p = sub.add_parser(
        "worlds", parents=parents,
        help="list the built-in worlds",
        description="List the built-in worlds with their size, rooms, doors "
                    "and obstacles.")
    p.set_defaults(func=cmd_worlds)


def cmd_worlds(args: argparse.Namespace) -> int:
    from moprl.world import BUILTIN_WORLDS, load_world

    worlds = [load_world(n) for n in BUILTIN_WORLDS]
    if args.json:
        print_json({"worlds": [{
            "name": w.name, "width": w.width, "height": w.height, "rooms": list(w.room_labels),
            "doors": len(w.doors), "obstacles": w.num_obstacles, "atoms": sorted(w.atoms),
            "description": w.description} for w in worlds]})
        return EXIT_OK
    from rich.table import Table

    table = Table(title="built-in worlds")
    for col in ("name", "size", "rooms", "doors", "obstacles", "description"):
        table.add_column(col)
    for w in worlds:
        table.add_row(w.name, f"{w.width}x{w.height}", str(w.num_rooms), str(len(w.doors)),
                      str(w.num_obstacles), w.description)
    table_console().print(table)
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
