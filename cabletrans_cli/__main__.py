from cabletrans_cli.cli import app

app()
