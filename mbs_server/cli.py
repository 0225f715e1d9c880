"""``mbs-server``: the multibody server process.

Subcommands today: ``protocol`` (what this build speaks). The coupled ``run case.yaml`` driver
arrives with the multibody model; until then ``fsic-mock-server`` drives workers with
prescribed surface motion.
"""

from __future__ import annotations

import click

from protocol import schema

from . import __version__


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="mbs-server")
def main():
    """Multibody server of fsi-cosim (owns the time loop; binds, workers connect)."""


@main.command("protocol")
@click.option("--json", "as_json", is_flag=True, help="the full machine-readable schema")
def protocol_cmd(as_json: bool):
    """Print the protocol version, default endpoint and message types."""
    if as_json:
        click.echo(schema.to_json(), nl=False)
        return
    click.echo(f"protocol {schema.PROTOCOL_NAME} {schema.VERSION[0]}.{schema.VERSION[1]}, "
               f"default endpoint {schema.DEFAULT_ENDPOINT}")
    for m in schema.MESSAGES.values():
        click.echo(f"  {m.type:<16} {m.sender:<7} {m.doc}")
