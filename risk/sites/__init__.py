"""Sites and their inputs: the DEM and land cover (``rasters``), release areas, volume classes,
magnitude-frequency tables, vulnerability, trail sections and fences (``models``); the
functions that change them (``services``) and a few reads (``selectors``); the importers of
vector layers (``importers``) and the synthetic demo terrain (``demo_terrain``, pure)."""
