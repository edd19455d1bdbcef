"""``dhdyn completion bash|zsh``: a shell completion script, made from the parsers themselves.

Completes the commands, each command's options, the choices of options that have them, and the
MODEL argument with the shipped model names and ``.toml`` files.

    dhdyn completion bash > ~/.local/share/bash-completion/completions/dhdyn
    dhdyn completion zsh > ~/.zfunc/_dhdyn        # zsh, through bashcompinit
"""

from __future__ import annotations

import argparse
import shlex

SHELLS = ("bash", "zsh")


def register(subparsers):
    parser = subparsers.add_parser(
        "completion",
        help="print a shell completion script (bash or zsh)",
        description=(
            "Print a completion script for the shell: commands, options, their choices and\n"
            "the shipped model names.\n\n"
            "examples:\n"
            "  dhdyn completion bash > ~/.local/share/bash-completion/completions/dhdyn\n"
            '  eval "$(dhdyn completion bash)"      # this shell only\n'
            "  dhdyn completion zsh > ~/.zfunc/_dhdyn"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("shell", choices=SHELLS, help="the shell to complete in")
    parser.set_defaults(func=run)


def _commands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def bash_script(parser: argparse.ArgumentParser, models: list[str]) -> str:
    """The bash completion function for ``parser`` (also loaded by zsh's bashcompinit)."""
    commands = _commands(parser)
    cases = []
    for name, sub in commands.items():
        options, choices = [], []
        for action in sub._actions:
            options += [o for o in action.option_strings if o.startswith("--") or len(o) == 2]
            if action.choices and action.option_strings:
                words = " ".join(shlex.quote(str(c)) for c in action.choices)
                pattern = "|".join(action.option_strings)
                reply = f'COMPREPLY=($(compgen -W "{words}" -- "$cur"))'
                choices.append(f"            {pattern}) {reply}; return;;")
        takes_model = any(a.dest == "model" for a in sub._actions)
        positional = (
            '            COMPREPLY=($(compgen -W "$models" -- "$cur") '
            '$(compgen -f -X "!*.toml" -- "$cur") $(compgen -d -- "$cur"))'
            if takes_model
            else '            COMPREPLY=($(compgen -f -- "$cur"))'
        )
        if name == "completion":
            positional = f'            COMPREPLY=($(compgen -W "{" ".join(SHELLS)}" -- "$cur"))'
        cases.append(
            f"        {shlex.quote(name)})\n"
            f"          case \"$prev\" in\n" + "\n".join(choices) + ("\n" if choices else "")
            + "          esac\n"
            f'          if [[ "$cur" == -* ]]; then\n'
            f'            COMPREPLY=($(compgen -W "{" ".join(sorted(set(options)))}" -- "$cur"))\n'
            f"          else\n{positional}\n          fi;;"
        )  # fmt: skip
    return "\n".join(
        [
            "# dhdyn completion for bash (and zsh through bashcompinit), by `dhdyn completion`",
            "_dhdyn() {",
            '    local cur="${COMP_WORDS[COMP_CWORD]}" prev="${COMP_WORDS[COMP_CWORD-1]}"',
            f'    local models="{" ".join(models)}"',
            '    local cmd="" i',
            "    for ((i = 1; i < COMP_CWORD; i++)); do",
            '        if [[ "${COMP_WORDS[i]}" != -* ]]; then cmd="${COMP_WORDS[i]}"; break; fi',
            "    done",
            '    if [[ -z "$cmd" ]]; then',
            f'        COMPREPLY=($(compgen -W "{" ".join(commands)} --help --version" -- "$cur"))',
            "        return",
            "    fi",
            '    case "$cmd" in',
            *cases,
            "    esac",
            "}",
            "complete -o filenames -F _dhdyn dhdyn",
            "",
        ]
    )


def zsh_script(parser: argparse.ArgumentParser, models: list[str]) -> str:
    """The bash function under zsh's ``bashcompinit``."""
    return (
        "#compdef dhdyn\n# dhdyn completion for zsh; made by `dhdyn completion zsh`\n"
        "autoload -U +X bashcompinit && bashcompinit\n" + bash_script(parser, models)
    )


def run(args) -> int:
    from dhdyn.cli.main import build_parser
    from dhdyn.io.robot_file_read import shipped_models

    make = bash_script if args.shell == "bash" else zsh_script
    print(make(build_parser(), shipped_models()), end="")
    return 0
