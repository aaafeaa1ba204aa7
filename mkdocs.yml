# The documentation site: `python -m mkdocs build` (or `serve`) from the repository's root
# (tests/docs/test_site.py builds it so a broken link or API reference fails).
site_name: crm-cosim
site_description: Cluster regression model control of FMU plants, recorded to MCAP.
docs_dir: docs/manual
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Home: index.md
  - Installing: installing.md
  - The cluster regression model: model.md
  - Plants as FMUs: fmus.md
  - Closed-loop control: control.md
  - Scenarios, logs and replay: scenarios.md
  - Watching a run live: live.md
  - Sweeps: sweeps.md
  - The flow plant: plate.md
  - Errors: errors.md
  - Tests: tests.md
  - Performance: performance.md
  - Architecture: architecture.md
  - API reference: api.md

# the scenario key table of scenarios.md is generated from the schema's descriptions
hooks:
  - docs/scenario_keys.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

# identifiers in tables never break mid-word; long code lines wrap instead of scrolling
extra_css:
  - stylesheets/extra.css

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - pymdownx.highlight:  # a block's language as a class (language-text: program output)
      pygments_lang_class: true
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            extensions:
              - docs/griffe_pydantic_fields.py:PydanticFields
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
