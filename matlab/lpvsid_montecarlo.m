function [records, summary] = lpvsid_montecarlo(name, runs, varargin)
%LPVSID_MONTECARLO Run a seeded Monte-Carlo study of a built-in case.
%
%   RECORDS = LPVSID_MONTECARLO(CASE, RUNS, 'Name', Value, ...) runs RUNS
%   identifications of the built-in case CASE (`lpvsid cases` lists them:
%   verdult, bilinear, flapping-closed-loop, ...) as `lpvsid montecarlo`
%   does, each run's data a function of (seed, run) only. RECORDS is a
%   cell array of structs, one per run in run order, with the results
%   file's fields: run_id, vaf (per output), eigenvalues, lambda, method,
%   past, future, singular_values, model, seconds; a failed run has an
%   error field instead. [RECORDS, SUMMARY] also returns `lpvsid
%   summarize`'s summary per output.
%
%   Options (the names of `lpvsid montecarlo`'s flags without the dashes):
%     'seed'         the master seed (default 1)
%     'samples'      samples per record (default: the case's)
%     'snr'          SNR in dB (default: the case's; 'inf': noise-free)
%     'experiments'  records per run, identified together (default 1)
%     'shard'        'K/N': only the runs with id = K (mod N)
%     'method', 'past', 'future', 'order'   override the case's
%     'fail-fast'    true: stop at the first failed run
%     'out'          keep the results file (JSON lines) here
%     'resume'       true: with 'out', run only the runs it lacks
%     and the identification options of lpvsid_identify, as documented
%     there: 'reg', 'form', 'structure', 'bilinear', 'select',
%     'select-tol', 'low-rank', 'period', 'nu1', 'nu2', 'almost-periodic',
%     'basis', 'cca', 'constant-a', 'no-feedthrough', 'scale', 'offsets',
%     'memory-limit-gib', 'refine', 'refine-iterations',
%     'refine-tolerance', 'refine-floor', 'refine-weight', 'initial-state'.
%   Errors of the binary are MATLAB errors (lpvsid:cli) with its message.
%
%   See also LPVSID_IDENTIFY.
if nargin < 2
  error('lpvsid:usage', 'lpvsid: usage: records = lpvsid_montecarlo(case, runs, ''Name'', Value, ...)');
end
[args, p] = lpvsid_options(varargin, {'case', 'runs', 'out'});
if isfield(p, 'case') || isfield(p, 'runs')
  error('lpvsid:options', 'lpvsid: give the case and the runs as the first two arguments');
end
[dir, cleanup] = lpvsid_scratch(); %#ok<ASGLU>
if isfield(p, 'out')
  file = p.out;
else
  file = fullfile(dir, 'results.jsonl');
end
lpvsid_call([{'montecarlo', '--case', name}, lpvsid_options({'runs', runs}, {}), args, {'--out', file}]);
lines = regexp(fileread(file), '\r?\n', 'split');
lines = lines(~cellfun(@isempty, lines));
records = cellfun(@jsondecode, lines, 'UniformOutput', false);
if nargout > 1
  summary = jsondecode(lpvsid_call({'summarize', '--json', file}));
end
end
