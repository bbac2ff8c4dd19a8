"""The hand-written OpenAPI 3 description of the semkg HTTP API."""

from __future__ import annotations

from typing import Any

from semkg import __version__

__all__ = ["MAX_PAGE", "openapi_document"]

#: Largest ``limit`` and ``offset`` of ``/objects`` (a page beyond the
#: objects is empty; larger numbers are refused, not clamped).
MAX_PAGE = 1_000_000_000

_ERROR = {
    "description": "refused; the message says why (unknown names suggest the nearest)",
    "content": {
        "application/json": {
            "schema": {
                "type": "object",
                "required": ["error", "status"],
                "properties": {"error": {"type": "string"}, "status": {"type": "integer"}},
            }
        }
    },
}
_INTERVAL = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
_LABEL = {"type": "string", "enum": ["required", "optional", "not_required"]}
_NAMES = {
    "type": "string",
    "minLength": 1,
    "description": "comma-separated object names",
}


def _json(schema: dict[str, Any], description: str) -> dict[str, Any]:
    return {"description": description, "content": {"application/json": {"schema": schema}}}


_SCHEMAS: dict[str, Any] = {
    "ObjectsForAction": {
        "type": "object",
        "required": ["action", "rule", "objects"],
        "properties": {
            "action": {"type": "string"},
            "rule": {"type": "string", "enum": ["bayes", "thesis"]},
            "objects": {
                "type": "array",
                "items": {
                    "type": "object",
                    "required": [
                        "object",
                        "label",
                        "confidence",
                        "mean",
                        "interval",
                        "episodes",
                        "involved",
                        "undecided",
                    ],
                    "properties": {
                        "object": {"type": "string"},
                        "label": _LABEL,
                        "confidence": {"type": "number"},
                        "mean": {"type": "number"},
                        "interval": _INTERVAL,
                        "episodes": {"type": "integer"},
                        "involved": {"type": "integer"},
                        "undecided": {"type": "boolean"},
                    },
                },
            },
            "total": {
                "type": "integer",
                "description": "a page (limit or offset given): the action's objects in all",
            },
            "offset": {
                "type": "integer",
                "description": "a page: the position of its first object in the whole answer",
            },
            "label_counts": {
                "type": "object",
                "description": "a page: the action's objects per label, over the whole answer",
                "required": ["required", "optional", "not_required"],
                "properties": {
                    name: {"type": "integer"} for name in ("required", "optional", "not_required")
                },
            },
        },
    },
    "ActionsForObjects": {
        "type": "object",
        "required": ["objects", "closed_world", "actions"],
        "properties": {
            "objects": {"type": "array", "items": {"type": "string"}},
            "closed_world": {"type": "boolean"},
            "actions": {
                "type": "array",
                "items": {
                    "type": "object",
                    "required": ["action", "probability", "required_missing"],
                    "properties": {
                        "action": {"type": "string"},
                        "probability": {"type": "number"},
                        "required_missing": {"type": "array", "items": {"type": "string"}},
                    },
                },
            },
            "total": {
                "type": "integer",
                "description": "with limit: the number of actions in all",
            },
        },
    },
    "Relation": {
        "type": "object",
        "required": ["objects", "method", "actions", "path"],
        "properties": {
            "objects": {"type": "array", "items": {"type": "string"}},
            "method": {"type": "string", "enum": ["co_involvement", "product_of_means"]},
            "actions": {
                "type": "array",
                "items": {
                    "type": "object",
                    "required": ["action", "probability", "interval", "episodes", "co_involved"],
                    "properties": {
                        "action": {"type": "string"},
                        "probability": {"type": "number"},
                        "interval": _INTERVAL,
                        "episodes": {"type": "integer"},
                        "co_involved": {"type": ["integer", "null"]},
                    },
                },
            },
            "path": {"type": "array", "items": {"type": "string"}},
        },
    },
    "Health": {
        "type": "object",
        "description": "kb, actions and objects for a KB; dataset and named_graphs for a "
        "dataset served with --any-rdf",
        "required": ["status", "triples", "sparql_workers", "generation", "loaded_at"],
        "properties": {
            "status": {"type": "string", "enum": ["ok"]},
            "kb": {"type": "string"},
            "actions": {"type": "integer"},
            "objects": {"type": "integer"},
            "dataset": {"type": "string"},
            "named_graphs": {"type": "integer"},
            "triples": {"type": "integer"},
            "sparql_workers": {"type": "integer", "description": "SPARQL workers ready"},
            "generation": {"type": "integer"},
            "loaded_at": {"type": "string", "format": "date-time"},
            "store_reused": {
                "type": "boolean",
                "description": "the KB's store was opened from the store cache, not loaded",
            },
            "answer_cache": {
                "type": "object",
                "description": "answers kept for repeated requests to this KB",
                "required": ["entries", "bytes", "limit"],
                "properties": {
                    "entries": {"type": "integer"},
                    "bytes": {"type": "integer"},
                    "limit": {"type": "integer"},
                },
            },
        },
    },
}

_SPARQL_RESPONSES = {
    "200": {
        "description": "query results (SELECT/ASK by Accept: JSON, XML, CSV, TSV; "
        "CONSTRUCT/DESCRIBE: Turtle, N-Triples, JSON-LD, RDF/XML)",
        "content": {
            media: {"schema": {"type": "string"}}
            for media in (
                "application/sparql-results+json",
                "application/sparql-results+xml",
                "text/csv",
                "text/tab-separated-values",
                "text/turtle",
                "application/n-triples",
                "application/ld+json",
                "application/rdf+xml",
            )
        },
    },
    "400": {
        **_ERROR,
        "description": "the query is missing, repeated or cannot be read, nests too deep or has "
        "too many operators, or a graph name is not an IRI",
    },
    "403": {**_ERROR, "description": "SPARQL Update, LOAD or SERVICE (read-only endpoint)"},
    "406": {**_ERROR, "description": "no acceptable result format"},
    "413": {**_ERROR, "description": "request body or query over the size limit"},
    "415": {**_ERROR, "description": "unsupported request content type or charset"},
    "422": {**_ERROR, "description": "result over the size limit"},
    "503": {**_ERROR, "description": "query time limit exceeded or all workers busy"},
}


#: SPARQL 1.1 Protocol dataset selection (graphs the server holds; never fetched).
_DATASET_PARAMETERS = [
    {
        "name": name,
        "in": "query",
        "required": False,
        "schema": {"type": "array", "items": {"type": "string", "format": "iri"}},
        "style": "form",
        "explode": True,
        "description": "a graph the server holds, by name; replaces the query's FROM",
    }
    for name in ("default-graph-uri", "named-graph-uri")
]


def openapi_document() -> dict[str, Any]:
    """The OpenAPI 3.1 document of :func:`semkg.serve.create_app`."""
    ref = "#/components/schemas/"
    paths: dict[str, Any] = {
        "/objects": {
            "get": {
                "summary": "Objects for an action (required first)",
                "operationId": "objectsFor",
                "description": "Every object of the action, or a page of them with limit "
                "and offset (the answer then also says how many objects there are in all "
                "and how many carry each label).",
                "parameters": [
                    {
                        "name": "action",
                        "in": "query",
                        "required": True,
                        "schema": {"type": "string", "minLength": 1},
                    },
                    {
                        "name": "limit",
                        "in": "query",
                        "required": False,
                        "schema": {"type": "integer", "minimum": 1, "maximum": MAX_PAGE},
                        "description": "a page of this many objects (default: every object)",
                    },
                    {
                        "name": "offset",
                        "in": "query",
                        "required": False,
                        "schema": {"type": "integer", "minimum": 0, "maximum": MAX_PAGE},
                        "description": "position of the page's first object (default: 0)",
                    },
                ],
                "responses": {
                    "200": _json({"$ref": ref + "ObjectsForAction"}, "the objects of the action"),
                    "400": _ERROR,
                    "404": _ERROR,
                },
            }
        },
        "/actions": {
            "get": {
                "summary": "Posterior over actions given objects",
                "operationId": "actionsFor",
                "parameters": [
                    {"name": "objects", "in": "query", "required": True, "schema": _NAMES},
                    {
                        "name": "closed_world",
                        "in": "query",
                        "required": False,
                        "schema": {"type": "boolean", "default": False},
                    },
                    {
                        "name": "limit",
                        "in": "query",
                        "required": False,
                        "schema": {"type": "integer", "minimum": 1, "maximum": MAX_PAGE},
                        "description": "the most probable actions only (default: every one)",
                    },
                ],
                "responses": {
                    "200": _json(
                        {"$ref": ref + "ActionsForObjects"}, "actions, most probable first"
                    ),
                    "400": _ERROR,
                    "404": _ERROR,
                },
            }
        },
        "/health": {
            "get": {
                "summary": "Liveness and the KB being served",
                "operationId": "health",
                "responses": {"200": _json({"$ref": ref + "Health"}, "the server is up")},
            }
        },
        "/sparql": {
            "get": {
                "summary": "SPARQL 1.1 Protocol query (read-only)",
                "operationId": "sparqlGet",
                "parameters": [
                    {
                        "name": "query",
                        "in": "query",
                        "required": True,
                        "schema": {"type": "string"},
                    },
                    *_DATASET_PARAMETERS,
                ],
                "responses": _SPARQL_RESPONSES,
            },
            "post": {
                "summary": "SPARQL 1.1 Protocol query by POST (form or direct)",
                "operationId": "sparqlPost",
                "requestBody": {
                    "required": True,
                    "content": {
                        "application/x-www-form-urlencoded": {
                            "schema": {
                                "type": "object",
                                "required": ["query"],
                                "properties": {"query": {"type": "string"}},
                            }
                        },
                        "application/sparql-query": {"schema": {"type": "string"}},
                    },
                },
                "responses": _SPARQL_RESPONSES,
            },
        },
    }
    paths["/relation"] = {
        "get": {
            "summary": "How two objects are related (linking actions, explanation path)",
            "operationId": "relation",
            "parameters": [
                {
                    "name": "objects",
                    "in": "query",
                    "required": True,
                    "schema": _NAMES,
                    "description": "exactly two object names",
                }
            ],
            "responses": {
                "200": _json({"$ref": ref + "Relation"}, "the relation"),
                "400": _ERROR,
                "404": _ERROR,
            },
        }
    }
    return {
        "openapi": "3.1.0",
        "info": {
            "title": "semkg",
            "version": __version__,
            "description": "Which objects an action needs, learned from human demonstrations: "
            "the three questions as JSON, and a read-only SPARQL 1.1 endpoint.",
        },
        "paths": dict(sorted(paths.items())),
        "components": {"schemas": _SCHEMAS},
    }
