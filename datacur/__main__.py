from datacur.cli import main

main()
