"""What a run is: :class:`~app.core.scenario.definition.Scenario` and its rules, the named cases and
textbook forms, preset files and link codes. Imports the model and control layers."""
