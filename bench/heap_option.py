"""The benches' --default-heap option: run as `nsb` runs (the heap kept) unless told otherwise."""

from __future__ import annotations

import argparse

from nsbcontrol.heap import keep_heap


def add(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--default-heap", action="store_true",
                    help="leave glibc's heap as it is (by default the heap is kept, as `nsb` keeps it)")


def apply(args: argparse.Namespace) -> None:
    """Keep the heap unless --default-heap, and print which heap the bench runs with."""
    kept = not args.default_heap and keep_heap()
    print("heap: " + ("kept (nsbcontrol.heap.keep_heap, as nsb and its study workers run)" if kept else
                      "the allocator's default (freed memory goes back to the system)"))
