site_name: semkg
site_description: Which objects an action needs, learned from human demonstrations
docs_dir: docs
exclude_docs: |
  hooks.py

theme:
  name: material
  font: false          # no web fonts fetched, at build or when reading
  features:
    - navigation.sections
    - content.code.copy

plugins:
  - search             # built offline; the index ships with the site
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true

hooks:
  - docs/hooks.py

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Guide:
      - The method and the two rules: method.md
      - Inputs: inputs.md
      - Your own recordings: recordings.md
      - Ontology, RDF and SPARQL: rdf.md
      - Triple stores and KnowRob: stores.md
      - semkg in KnowRob: knowrob.md
      - Exports: exports.md
      - Serving over HTTP: serving.md
      - Analysis: analysis.md
      - Evaluation on real data: evaluation.md
      - Benchmarks: benchmarks.md
  - Reference:
      - Design and contracts: design.md
      - Command line: cli.md
      - "Python API: knowledge base": api.md
      - "Python API: RDF, SPARQL, serving": api-rdf.md
      - "Python API: analysis, recordings": api-analysis.md
