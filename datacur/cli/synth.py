import click


@click.command("synth")
def synth_command() -> None:
    """(being written)"""
    raise click.ClickException("datacur synth is not written yet")
