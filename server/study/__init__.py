"""User studies: participants, counterbalanced sessions, NASA-TLX and analyses."""
