import click


@click.command("index")
def index_command() -> None:
    """(being written)"""
    raise click.ClickException("datacur index is not written yet")
