"""The localization service: an HTTP API over ``Localizer`` and a web page with the map."""
