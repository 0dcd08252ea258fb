# ruff: noqa: E501  (template lines are long by nature)
"""The sweep report's templates (markdown and HTML; the HTML one is rendered with autoescape)."""

MD = """# Sweep: {{ r.problem.id }}

{{ r.problem.spec.title }}

- samples: {{ s.samples }} (seed {{ s.seed }}), grid points: {{ s.success_by_gain_point | length }}, rows: {{ s.rows }}
- failed simulations: {{ s.failed }}
- success rate: {{ "%.4f" | format(s.success_rate) if s.success_rate is not none else "-" }} (criteria {{ s.success }} on {{ s.judged_runs | join(", ") }})
- plan: {{ s.plan.stage }}, T = {{ "%.6g" | format(s.plan.T) }} s ({{ s.plan.verdict }})
- integration: {{ stack_note }}

## Metrics (rows that simulated)

| metric | mean | p5 | p50 | p95 | max |
|---|---|---|---|---|---|
{% for k, v in s.metrics.items() %}| {{ k }} | {% for q in ["mean", "p5", "p50", "p95", "max"] %}{{ "%.4g" | format(v[q]) if v[q] is not none else "-" }} | {% endfor %}
{% endfor %}
## Success over the gain grid

| grid point | gains | rows | success rate |
|---|---|---|---|
{% for g in s.success_by_gain_point %}| {{ g.gain_point }} | {{ g.label }} | {{ g.rows }} | {{ "%.4f" | format(g.success_rate) if g.success_rate is not none else "-" }} |
{% endfor %}
## Worst samples

| file | sample | grid point | {{ names | join(" | ") }} | status | {% for x in runs %}{{ x }} e(T) | {% endfor %}reason |
|---|---|---|{% for n in names %}---|{% endfor %}---|{% for x in runs %}---|{% endfor %}---|
{% for w in worst %}| worst_{{ loop.index0 }}.yaml | {{ w.sample }} | {{ w.gain_point }} | {% for n in names %}{{ "%.6g" | format(w[n]) }} | {% endfor %}{{ w.status }} | {% for x in runs %}{{ "%.4g" | format(w[x ~ "_final_error_q"]) if w.get(x ~ "_final_error_q") is not none else "-" }} | {% endfor %}{{ w.reason or w.miss }} |
{% endfor %}
## Figures

{% for f in figs %}![{{ f }}]({{ f }}.svg)
{% endfor %}"""

HTML = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>Sweep: {{ r.problem.id }}</title>
<style>body{font-family:sans-serif;max-width:1000px;margin:auto}table{border-collapse:collapse}
td,th{border:1px solid #ccc;padding:2px 6px;font-size:13px}pre{background:#f6f6f6;padding:6px;overflow:auto}</style>
</head><body>
<h1>Sweep: {{ r.problem.id }}</h1>
<p>{{ r.problem.spec.title }}</p>
<ul>
<li>samples: {{ s.samples }} (seed {{ s.seed }}), grid points: {{ s.success_by_gain_point | length }}, rows: {{ s.rows }}</li>
<li>failed simulations: {{ s.failed }}</li>
<li>success rate: {{ "%.4f" | format(s.success_rate) if s.success_rate is not none else "-" }} (criteria {{ s.success }} on {{ s.judged_runs | join(", ") }})</li>
<li>plan: {{ s.plan.stage }}, T = {{ "%.6g" | format(s.plan.T) }} s ({{ s.plan.verdict }})</li>
<li>integration: {{ stack_note }}</li>
</ul>
<h2>Metrics</h2>
<table><tr><th>metric</th><th>mean</th><th>p5</th><th>p50</th><th>p95</th><th>max</th></tr>
{% for k, v in s.metrics.items() %}<tr><td>{{ k }}</td>{% for q in ["mean", "p5", "p50", "p95", "max"] %}<td>{{ "%.4g" | format(v[q]) if v[q] is not none else "-" }}</td>{% endfor %}</tr>
{% endfor %}</table>
<h2>Figures</h2>
{% for f in figs %}<figure>{{ svgs[f] }}</figure>
{% endfor %}
<h2>Success over the gain grid</h2>
<table><tr><th>grid point</th><th>gains</th><th>rows</th><th>success rate</th></tr>
{% for g in s.success_by_gain_point %}<tr><td>{{ g.gain_point }}</td><td>{{ g.label }}</td><td>{{ g.rows }}</td><td>{{ "%.4f" | format(g.success_rate) if g.success_rate is not none else "-" }}</td></tr>
{% endfor %}</table>
<h2>Worst samples</h2>
<table><tr><th>file</th><th>sample</th><th>grid point</th>{% for n in names %}<th>{{ n }}</th>{% endfor %}<th>status</th>{% for x in runs %}<th>{{ x }} e(T)</th>{% endfor %}<th>reason</th></tr>
{% for w in worst %}<tr><td>worst_{{ loop.index0 }}.yaml</td><td>{{ w.sample }}</td><td>{{ w.gain_point }}</td>{% for n in names %}<td>{{ "%.6g" | format(w[n]) }}</td>{% endfor %}<td>{{ w.status }}</td>{% for x in runs %}<td>{{ "%.4g" | format(w[x ~ "_final_error_q"]) if w.get(x ~ "_final_error_q") is not none else "-" }}</td>{% endfor %}<td>{{ w.reason or w.miss }}</td></tr>
{% endfor %}</table>
<h2>Problem</h2>
<pre>{{ problem_yaml }}</pre>
</body></html>
"""
