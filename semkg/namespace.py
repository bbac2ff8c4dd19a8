"""The ``semkg:`` vocabulary as an rdflib :class:`DefinedNamespace`.

A typo in a term is an error, not a new IRI (``_fail = True``). The terms
mirror ``ontology/semkg.ttl``; ``tests/test_namespace.py`` keeps the two in
sync.
"""

from __future__ import annotations

from rdflib import Namespace, URIRef
from rdflib.namespace import DefinedNamespace

__all__ = ["DEFAULT_KB_BASE", "SEMKG", "SEMKG_IRI"]

SEMKG_IRI = "https://w3id.org/semkg/ontology#"
DEFAULT_KB_BASE = "https://w3id.org/semkg/kb/"


class SEMKG(DefinedNamespace):
    """Terms of the semkg ontology."""

    _NS = Namespace(SEMKG_IRI)
    _fail = True

    # classes
    Action: URIRef
    Object: URIRef
    Involvement: URIRef
    InvolvementLevel: URIRef
    KnowledgeBaseBuild: URIRef
    PairStorage: URIRef
    # which pairs a KB file holds a node for (individuals of PairStorage)
    EveryPair: URIRef
    EvidencePairs: URIRef
    # level individuals
    Required: URIRef
    Optional: URIRef
    NotRequired: URIRef
    # structure of an involvement node, and scores on action classes (annotation
    # properties: class IRIs as values, or values on classes)
    action: URIRef
    object: URIRef
    level: URIRef
    position: URIRef
    # the OWL export's view of an involvement node (semkg.owl)
    concernsAction: URIRef
    concernsObject: URIRef
    posteriorProbability: URIRef
    totalLogOneMinusMean: URIRef
    totalLogNotInvolved: URIRef
    actionEpisodes: URIRef
    logActionPrior: URIRef
    priorEffect: URIRef
    sizeCounts: URIRef
    logSizeCorrectionOther: URIRef
    # the closed world's size term (semkg.recognition.SizeModel), for SPARQL
    SizeCorrection: URIRef
    forAction: URIRef
    involvedObjects: URIRef
    logSizeCorrection: URIRef
    # role hints of an involvement node (semkg.roles)
    RoleHint: URIRef
    Instrument: URIRef
    Patient: URIRef
    Incidental: URIRef
    Device: URIRef
    roleHint: URIRef
    roleConfidence: URIRef
    # object properties for DL reasoners
    involvesObject: URIRef
    requiresObject: URIRef
    # numbers of an involvement node
    confidence: URIRef
    alpha: URIRef
    beta: URIRef
    pseudoAlpha: URIRef
    pseudoBeta: URIRef
    posteriorMean: URIRef
    logMean: URIRef
    logOneMinusMean: URIRef
    logInvolved: URIRef
    logNotInvolved: URIRef
    involvementTypeCounts: URIRef
    credibleLower: URIRef
    credibleUpper: URIRef
    probabilityRequired: URIRef
    probabilityOptional: URIRef
    probabilityNotRequired: URIRef
    episodes: URIRef
    involvedEpisodes: URIRef
    graspedEpisodes: URIRef
    movedEpisodes: URIRef
    stateChangedEpisodes: URIRef
    undecided: URIRef
    relevantFor: URIRef
    episodesToDecide: URIRef
    # provenance of a build
    decisionRule: URIRef
    requiredThreshold: URIRef
    notRequiredThreshold: URIRef
    decisiveness: URIRef
    credibleLevel: URIRef
    priorAlpha: URIRef
    priorBeta: URIRef
    priorModel: URIRef
    priorIntercept: URIRef
    priorConcentration: URIRef
    temperatureNamesOpen: URIRef
    temperatureNamesClosed: URIRef
    temperatureTypesOpen: URIRef
    temperatureTypesClosed: URIRef
    temperatureSource: URIRef
    typeConcentration: URIRef
    actionPrior: URIRef
    episodeCount: URIRef
    involvedEstimated: URIRef
    unmeasuredCriterion: URIRef
    pairStorage: URIRef
