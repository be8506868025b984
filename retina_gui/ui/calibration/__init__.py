"""The calibration wizard (paper section 5.2): the panel (`wizard`), its pages (`pages`) and the
state they share (`state`); the pages reach the panel only through `state.WizardHost`."""
