from swingctl.cli import main

main()
