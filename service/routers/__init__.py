"""One router per resource: maps, plans (with missions), vehicles, flights, replays, health."""
