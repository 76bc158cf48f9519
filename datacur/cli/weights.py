import click


@click.command("weights")
def weights_command() -> None:
    """(being written)"""
    raise click.ClickException("datacur weights is not written yet")
