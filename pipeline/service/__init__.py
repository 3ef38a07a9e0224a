"""A model folder's controller as a service a robot cell calls over HTTP (thesis section 4.4:
the controller runs beside the cell, not inside it): :mod:`~pipeline.service.server` serves it,
:mod:`~pipeline.service.client` calls it, :mod:`~pipeline.service.protocol` is what they send."""
