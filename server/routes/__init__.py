"""The API's routes, one router per part: health, library, gaits, query, viewer, and the page.

Each module holds an ``APIRouter`` named ``router``; ``create_app`` includes them in
this order (which is the order of the OpenAPI paths).
"""
