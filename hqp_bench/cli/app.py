"""The ``hqp-bench`` parser and dispatch: every command module adds its subcommand, in the
order of :data:`COMMANDS` (the order of ``hqp-bench --help``)."""

from __future__ import annotations

import argparse
import sys
from importlib import import_module

#: the command modules (``hqp_bench.cli.<name>``), each with ``add_parser(subparsers)``
COMMANDS = ("demo", "run", "validate", "list", "report", "view", "experiments", "compare",
            "golden", "sweep", "strategies", "bench")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hqp-bench", description="Strict HQP inverse-dynamics "
                                "control with continuous task transitions (Kim et al. 2019).")
    sub = p.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        import_module(f"hqp_bench.cli.{name}").add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run one command. Whatever a command leaves unhandled ends here as one line, never a
    traceback (docs/robustness.md): Ctrl-C, SIGTERM or SIGHUP (also during start-up) exit 130;
    a file that cannot be written (a full disk, /dev/full) exits 2 naming it; a reader that
    closed the pipe (``| head``) ends the output quietly, exit 141 (128 + SIGPIPE, as a shell
    reports a command killed by it)."""
    import signal

    prog = "hqp-bench"
    old: dict = {}
    try:  # (the imports too: a Ctrl-C may come while they run)
        from hqp_bench.exits import INTERRUPT_SIGNALS, sigterm_as_interrupt

        old = {sig: signal.getsignal(sig) for sig in INTERRUPT_SIGNALS}
        sigterm_as_interrupt()
        args = build_parser().parse_args(argv)
        prog = f"hqp-bench {args.command}"
        code = args.func(args)
        sys.stdout.flush()  # here, so that a write error is this command's, not the exit's
        return code
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130  # (exits.EXIT_INTERRUPTED; written out: exits may not have been imported)
    except ImportError as exc:
        # a Ctrl-C inside an extension module's initialisation comes out as that module's
        # "ImportError: initialization failed", the KeyboardInterrupt its context
        if not _caused_by_interrupt(exc):
            raise
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader is gone: nothing more to say
        _drop_stdout()
        return 128 + 13
    except OSError as exc:  # one with no file named is the output's (print, the final flush)
        if exc.filename is None and exc.strerror:
            _drop_stdout()
            what = f"cannot write the output: {exc.strerror}"
        else:
            from hqp_bench.io.files import describe_os_error

            what = describe_os_error(exc)
        print(f"{prog}: {what}", file=sys.stderr)
        return 2  # exits.EXIT_BAD_INPUT
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _caused_by_interrupt(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt is in ``exc``'s chain of causes and contexts."""
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return False


def _drop_stdout() -> None:
    """Point stdout at /dev/null: what is still buffered for a closed pipe or a full device
    must not fail again (as a second message) when Python flushes it at exit."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


if __name__ == "__main__":
    sys.exit(main())
