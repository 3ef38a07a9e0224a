from sim_collect.cli import app

app(prog_name="python -m sim_collect")
